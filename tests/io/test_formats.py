"""The files a run writes match the specification tables of docs/formats.md, both ways.

The tables after ``<!-- spec: NAME -->`` lines in docs/formats.md are the single source: every
row marked ``always`` must be in the files of a real run (and of its restart) with the type,
shape and dtype the row gives, and every attribute, group and dataset in those files must have
a row.  A drift of the writer or of the page fails here (docs/formats.md#how-the-tables-are-checked).
"""

import json
import os
import re

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_pyrmb

SPEC_PAGE = os.path.join(ROOT, "docs", "formats.md")
SPEC_MARK = re.compile(r"^<!--\s*spec:\s*([\w.]+)\s*-->\s*$")
#: The tables the page must have (a renamed or lost marker must not pass silently).
TABLES = (
    "trajectory.attrs",
    "trajectory.items",
    "trajectory.shape_attrs",
    "checkpoint.attrs",
    "checkpoint.items",
)

#: A small, fast run: two species (so /shapes has two groups), free space, two rk2a steps.
SHAPES = {"sphere42": 42, "cube125": 125}
COUNTS = {"sphere42": 2, "cube125": 1}
RUN = [
    "run",
    "-rmb_mobility",
    "free",
    "-rmb_shapes",
    "sphere42:2,cube125:1",
    "-rmb_phi",
    "0.02",
    "-rmb_seed",
    "4",
    "-rmb_dt",
    "0.1",
    "-rmb_quiet",
    "-rmb_checkpoint_every",
    "1",
]


# ------------------------------------------------------------------------------ the spec page


def _cell(text):
    return text.strip().replace("`", "").strip()


def read_spec(path=SPEC_PAGE):
    """{table name: [row dict keyed by the header cells]} of the marked tables."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    tables = {}
    i = 0
    while i < len(lines):
        m = SPEC_MARK.match(lines[i].strip())
        i += 1
        if not m:
            continue
        while i < len(lines) and not lines[i].strip():
            i += 1
        block = []
        while i < len(lines) and lines[i].strip().startswith("|"):
            block.append([_cell(c) for c in lines[i].strip().strip("|").split("|")])
            i += 1
        assert len(block) >= 2 and set("".join(block[1])) <= set("-: "), (
            f"{path}: the table after spec {m.group(1)} is malformed"
        )
        header = block[0]
        rows = []
        for cells in block[2:]:
            assert len(cells) == len(header), (
                f"{path}: spec {m.group(1)}: row {cells} has {len(cells)} cells, header {len(header)}"
            )
            rows.append(dict(zip(header, cells)))
        assert m.group(1) not in tables, f"{path}: spec {m.group(1)} appears twice"
        tables[m.group(1)] = rows
    return tables


@pytest.fixture(scope="module")
def spec():
    tables = read_spec()
    assert sorted(tables) == sorted(TABLES)
    for name, rows in tables.items():
        assert rows, f"spec table {name} is empty"
        for row in rows:
            assert row["presence"] in ("always", "optional"), row
    return tables


# ------------------------------------------------------------------------------ comparisons


def check_type(kind, value):
    """Whether an attribute value, as h5py returns it, has the type a spec row names."""
    if kind == "str":
        return isinstance(value, str)
    if kind == "JSON str":
        if not isinstance(value, str):
            return False
        try:
            json.loads(value)
        except ValueError:
            return False
        return True
    if kind == "int":
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if kind == "float":
        return isinstance(value, (float, np.floating))
    if kind == "bool":
        return isinstance(value, (bool, np.bool_))
    if kind == "list of str":
        return (
            isinstance(value, np.ndarray)
            and value.ndim == 1
            and all(isinstance(x, (str, bytes)) for x in value.tolist())
        )
    if kind == "list of float":
        return isinstance(value, np.ndarray) and value.ndim == 1 and np.issubdtype(value.dtype, np.floating)
    raise AssertionError(f"docs/formats.md: unknown attribute type {kind!r}")


def check_attrs(where, attrs, rows, problems):
    listed = {r["attribute"]: r for r in rows}
    for name, row in listed.items():
        if name not in attrs:
            if row["presence"] == "always":
                problems.append(f"{where}: attribute {name!r} of the spec is not written")
            continue
        if not check_type(row["type"], attrs[name]):
            problems.append(f"{where}: attribute {name!r} = {attrs[name]!r} is not of type {row['type']!r}")
    for name in attrs:
        if name not in listed:
            problems.append(f"{where}: attribute {name!r} is written but not in the spec")


def check_shape(where, spec_shape, shape, sizes, problems):
    words = [w.strip() for w in spec_shape.strip().strip("()").split(",") if w.strip()]
    if len(words) != len(shape):
        problems.append(f"{where}: shape {shape}, spec {spec_shape}")
        return
    for w, n in zip(words, shape):
        if w.isdigit():
            ok = int(w) == n
        else:
            ok = sizes.setdefault(w, n) == n  # known sizes, or one value per file
        if not ok:
            problems.append(f"{where}: shape {shape}, spec {spec_shape} with {w} = {sizes.get(w)}")


def check_dtype(where, spec_dtype, dtype, problems):
    if spec_dtype == "any":
        return
    if spec_dtype == "str":
        ok = h5py.check_string_dtype(dtype) is not None
    else:
        ok = np.dtype(spec_dtype) == dtype
    if not ok:
        problems.append(f"{where}: dtype {dtype}, spec {spec_dtype}")


def check_items(where, f, rows, sizes, species_names, n_blobs, problems):
    """Groups and datasets of an open file against spec rows; attributes of /shapes/<name>."""
    found = {}

    def visit(name, obj):  # returns None: visititems stops at anything else
        found["/" + name] = obj

    f.visititems(visit)
    listed = {}
    for row in rows:
        names = species_names if "<name>" in row["path"] else [None]
        for s in names:
            path = row["path"].replace("<name>", s) if s else row["path"]
            listed[path] = (row, s)
    for path, (row, s) in listed.items():
        obj = found.get(path)
        if obj is None:
            if row["presence"] == "always":
                problems.append(f"{where}: {row['kind']} {path} of the spec is not written")
            continue
        kind = "dataset" if isinstance(obj, h5py.Dataset) else "group"
        if kind != row["kind"]:
            problems.append(f"{where}: {path} is a {kind}, spec {row['kind']}")
            continue
        if kind == "dataset":
            local = dict(sizes, n=n_blobs[s]) if s else dict(sizes)
            check_shape(f"{where}:{path}", row["shape"], obj.shape, local, problems)
            for k, v in local.items():  # symbols bound here hold for the whole file
                if k != "n":
                    sizes.setdefault(k, v)
            check_dtype(f"{where}:{path}", row["dtype"], obj.dtype, problems)
    for path in found:
        if path not in listed:
            problems.append(f"{where}: {path} is written but not in the spec")


def check_trajectory(path, spec, n_frames, problems):
    with h5py.File(path, "r") as f:
        attrs = dict(f.attrs)
        check_attrs(path, attrs, spec["trajectory.attrs"], problems)
        names = [x.decode() if isinstance(x, bytes) else str(x) for x in attrs["species_names"]]
        assert names == list(COUNTS)
        sizes = {"T": n_frames, "M": sum(COUNTS.values()), "N": sum(SHAPES[s] * c for s, c in COUNTS.items())}
        check_items(path, f, spec["trajectory.items"], sizes, names, SHAPES, problems)
        for s in names:
            check_attrs(
                f"{path}:/shapes/{s}", dict(f["shapes"][s].attrs), spec["trajectory.shape_attrs"], problems
            )
        # the spec's conventions that a type alone does not show
        t_s = float(attrs["t_s"])
        assert t_s == pytest.approx(1.0 / float(attrs["U0"]), rel=1e-12)
        assert float(attrs["dt"]) == pytest.approx(0.1 * t_s, rel=1e-12)
        assert float(attrs["L"]) == 0.0 and float(attrs["box_L"]) > 0.0  # free space, MC box


def check_checkpoint(path, spec, problems):
    with h5py.File(path, "r") as f:
        attrs = dict(f.attrs)
        check_attrs(path, attrs, spec["checkpoint.attrs"], problems)
        sizes = {"M": sum(COUNTS.values()), "N": sum(SHAPES[s] * c for s, c in COUNTS.items())}
        check_items(path, f, spec["checkpoint.items"], sizes, list(COUNTS), SHAPES, problems)
        assert json.loads(attrs["rng_state"]) == {"seed": 4}


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A two-step run, then a restart of it to three steps (the restart appends to the files)."""
    out = tmp_path_factory.mktemp("formats") / "run"
    run_pyrmb(RUN + ["-rmb_steps", "2", "-rmb_output", str(out)], check=True)
    with h5py.File(out / "trajectory.h5", "r") as f:
        first = {"frames": f["frames/step"].shape[0]}
    first["checkpoint"] = (out / "checkpoint.h5").read_bytes()
    run_pyrmb(RUN + ["-rmb_steps", "3", "-rmb_output", str(out), "-rmb_restart"], check=True)
    return out, first


def test_spec_tables_parse(spec):
    attrs = [r["attribute"] for r in spec["trajectory.attrs"]]
    assert len(attrs) == len(set(attrs))
    for r in spec["trajectory.items"] + spec["checkpoint.items"]:
        assert r["kind"] in ("group", "dataset") and r["path"].startswith("/"), r


def test_files_of_a_run_and_its_restart_match_the_spec(spec, run_folder, tmp_path):
    out, first = run_folder
    problems = []
    # the restarted run: frames 0..3, and its newest and previous checkpoints
    check_trajectory(out / "trajectory.h5", spec, 4, problems)
    check_checkpoint(out / "checkpoint.h5", spec, problems)
    check_checkpoint(out / "checkpoint.prev.h5", spec, problems)
    # the first run's final checkpoint, as it was before the restart
    saved = tmp_path / "checkpoint.h5"
    saved.write_bytes(first["checkpoint"])
    check_checkpoint(saved, spec, problems)
    assert first["frames"] == 3
    assert not problems, "docs/formats.md and the writer disagree:\n  " + "\n  ".join(problems)


def test_a_drift_is_caught(spec, run_folder):
    """The comparison itself: an extra attribute, a missing row and a wrong type all fail."""
    out, _ = run_folder
    with h5py.File(out / "trajectory.h5", "r") as f:
        attrs = dict(f.attrs)
    rows = spec["trajectory.attrs"]
    problems = []
    check_attrs("x", dict(attrs, surprise=1), rows, problems)
    assert any("surprise" in p for p in problems)
    problems = []
    check_attrs("x", attrs, [r for r in rows if r["attribute"] != "t_s"], problems)
    assert any("'t_s'" in p for p in problems)
    problems = []
    check_attrs("x", dict(attrs, seed="1"), rows, problems)
    assert any("'seed'" in p for p in problems)
