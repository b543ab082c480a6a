"""Trajectory and checkpoint files (docs/formats.md): writing, reading, restart, atomicity."""

import json
import os
import warnings
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from conftest import child_env
from pyrmb.errors import UserError
from pyrmb import io as rmbio
from pyrmb.io import TrajectoryWriter, load_checkpoint, read_trajectory, write_checkpoint
from pyrmb.io.checkpoint import _checksum as trajio_checksum
from pyrmb.analysis.synthetic import synthetic_attrs, toy_shape

M = 5


def _writer(tmp_path, m=M):
    species = np.array([0, 0, 1, 1, 1][:m])
    shapes = [toy_shape("sphere42"), toy_shape("cube125", a=0.1746)]
    attrs = synthetic_attrs(m, 10.0, shapes_label="sphere42:2+cube125:3")
    return TrajectoryWriter(tmp_path / "trajectory.h5", attrs, shapes, species)


def _frame(k, m=M):
    rng = np.random.default_rng(k)
    th = rng.standard_normal((m, 4))
    th /= np.linalg.norm(th, axis=1, keepdims=True)
    return dict(
        step=10 * k,
        time=0.5 * k,
        q=rng.uniform(0, 10, (m, 3)),
        theta=th,
        u=rng.standard_normal((m, 3)),
        omega=rng.standard_normal((m, 3)),
        iterations=k + 3,
        residual=1e-7 * k,
    )


def _write_frames(w, ks):
    for k in ks:
        w.append(**_frame(k))


def test_roundtrip_attributes_and_frames(tmp_path):
    w = _writer(tmp_path)
    _write_frames(w, range(4))
    w.close()
    tr = read_trajectory(tmp_path)  # a folder works too
    assert tr.attrs["format"] == "pyrmb-trajectory" and tr.attrs["format_version"] == 1
    assert tr.attrs["frame"].startswith("zero-volume-flux frame")
    assert tr.species_names == ["sphere42", "cube125"]
    assert tr.n_bodies == M and tr.n_frames == 4
    assert tr.shapes[1].a == pytest.approx(0.1746) and tr.shapes[1].index == 1
    assert tr.shapes[0].r_ref.shape == (6, 3)
    np.testing.assert_array_equal(tr.species, [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(tr.step, [0, 10, 20, 30])
    f2 = _frame(2)
    np.testing.assert_array_equal(tr.q[2], f2["q"])
    np.testing.assert_array_equal(tr.theta[2], f2["theta"])
    np.testing.assert_array_equal(tr.read("u", 2, 3)[0], f2["u"])
    np.testing.assert_array_equal(tr.read_frames("omega", [1, 2])[1], f2["omega"])
    assert tr.iterations.dtype == np.int32 and tr.iterations[3] == 6
    with h5py.File(tmp_path / "trajectory.h5") as f:
        assert f["frames/q"].maxshape == (None, M, 3) and f["frames/q"].chunks is not None


def test_existing_file_is_not_overwritten(tmp_path):
    _writer(tmp_path).close()
    with pytest.raises(UserError, match="exists"):
        _writer(tmp_path)


def test_missing_root_attribute_is_named(tmp_path):
    attrs = synthetic_attrs(M, 10.0)
    del attrs["U0"]
    with pytest.raises(ValueError, match="U0"):
        TrajectoryWriter(tmp_path / "t.h5", attrs, [toy_shape()], np.zeros(M, int))


def test_reopen_truncates_and_appends(tmp_path):
    w = _writer(tmp_path)
    _write_frames(w, range(6))
    w.close()
    w = TrajectoryWriter.reopen(tmp_path / "trajectory.h5", truncate_to_frames=3)
    assert w.n_frames == 3
    _write_frames(w, [7, 8])
    w.close()
    tr = read_trajectory(tmp_path / "trajectory.h5")
    np.testing.assert_array_equal(tr.step, [0, 10, 20, 70, 80])
    np.testing.assert_array_equal(tr.q[3], _frame(7)["q"])
    with pytest.raises(UserError, match="cannot continue"):
        TrajectoryWriter.reopen(tmp_path / "trajectory.h5", truncate_to_frames=9)


def test_sigkill_after_flush_leaves_a_continuable_trajectory(tmp_path):
    """The restart path: frames up to the last flush survive a SIGKILL of the writer."""
    import subprocess
    import sys

    code = f"""
import os, signal, sys
import numpy as np
from pyrmb.analysis.synthetic import synthetic_attrs, toy_shape
from pyrmb.io import TrajectoryWriter
w = TrajectoryWriter({str(tmp_path / "trajectory.h5")!r}, synthetic_attrs(3, 10.0), [toy_shape()], np.zeros(3, int))
def frame(k):
    return dict(step=k, time=0.1 * k, q=np.full((3, 3), k + 1.0), theta=np.tile([1.0, 0, 0, 0], (3, 1)),
                u=np.ones((3, 3)), omega=np.ones((3, 3)), iterations=1, residual=0.0)
for k in range(5):
    w.append(**frame(k))
w.flush()
for k in range(5, 9):
    w.append(**frame(k))
os.kill(os.getpid(), signal.SIGKILL)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=child_env())
    assert out.returncode == -9, out.stderr
    tr = read_trajectory(tmp_path)
    assert tr.n_frames >= 5
    w = TrajectoryWriter.reopen(tmp_path / "trajectory.h5", truncate_to_frames=5)
    w.close()
    tr = read_trajectory(tmp_path)
    assert tr.n_frames == 5 and np.all(tr.q[4] == 5.0)


def test_leftover_temporary_checkpoint_is_harmless(tmp_path):
    write_checkpoint(tmp_path, _state(10))
    (tmp_path / "checkpoint.h5.tmp").write_bytes(b"half a file")  # crash while writing
    assert load_checkpoint(tmp_path)["step"] == 10
    write_checkpoint(tmp_path, _state(20))
    assert load_checkpoint(tmp_path)["step"] == 20


def test_xdmf_is_wellformed_and_references_existing_datasets(tmp_path):
    w = _writer(tmp_path)
    _write_frames(w, range(3))
    w.flush()
    x = tmp_path / "trajectory.xdmf"
    root = ET.parse(x).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    coll = root.find("Domain/Grid")
    assert coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    assert len(grids) == 3
    assert [float(g.find("Time").get("Value")) for g in grids] == [0.0, 0.5, 1.0]
    with h5py.File(tmp_path / "trajectory.h5", "r") as f:
        for g in grids:
            assert g.find("Topology").get("TopologyType") == "Polyvertex"
            assert int(g.find("Topology").get("NumberOfElements")) == M
            names = {a.get("Name") for a in g.findall("Attribute")}
            assert names == {"theta", "u", "omega", "species"}
            for item in g.iter("DataItem"):
                if item.get("Format") == "HDF":
                    ref, _, sel = item.text.strip().partition("|")  # file:/dataset|slab
                    fname, dset = ref.split(":")
                    assert fname == "trajectory.h5" and dset in f
                    dims = tuple(int(v) for v in item.get("Dimensions").split())
                    if sel:  # start:stride:count:dataset shape
                        start, stride, count, full = ([int(v) for v in s.split()] for s in sel.split(":"))
                        assert tuple(full) == f[dset].shape and dims == tuple(count[1:])
                    else:
                        assert dims == f[dset].shape
    _write_frames(w, [3])
    w.close()  # refreshed on close
    assert len(ET.parse(x).getroot().find("Domain/Grid").findall("Grid")) == 4


def test_a_live_trajectory_can_be_read_by_another_process(tmp_path):
    import subprocess
    import sys

    w = _writer(tmp_path)
    _write_frames(w, range(3))
    w.flush()
    code = (
        "import sys; from pyrmb.io import read_trajectory; "
        "t = read_trajectory(sys.argv[1]); print(t.n_frames, t.u.shape)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=child_env()
    )
    w.close()
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "3"


def test_not_a_trajectory(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(UserError, match="not a pyrmb trajectory"):
        read_trajectory(p)
    q = tmp_path / "plain.h5"
    h5py.File(q, "w").close()
    with pytest.raises(UserError, match="no format attribute"):
        read_trajectory(q)
    t = tmp_path / "text.h5"
    t.write_text("hello")
    with pytest.raises(UserError, match="not a pyrmb trajectory"):
        read_trajectory(t)
    with pytest.raises(UserError, match="no such"):
        read_trajectory(tmp_path / "missing.h5")


def test_trajectory_missing_dataset_is_named(tmp_path):
    w = _writer(tmp_path)
    _write_frames(w, range(2))
    w.close()
    with h5py.File(tmp_path / "trajectory.h5", "r+") as f:
        del f["frames/omega"]
    with pytest.raises(UserError, match="frames/omega"):
        read_trajectory(tmp_path / "trajectory.h5")


# ----------------------------------------------------------------------------------------------
# checkpoints


def _state(step):
    rng = np.random.default_rng(step)
    return dict(
        step=step,
        time=0.1 * step,
        dt=0.1,
        ts_type="rk",
        options="-rmb_phi 0.1",
        case="sphere42:5 phi=0.1 L=10",
        n_bodies=M,
        L=10.0,
        rng_state=rng.bit_generator.state,
        frames_written=step // 10,
        q=rng.uniform(0, 10, (M, 3)),
        theta=np.tile([1.0, 0, 0, 0], (M, 1)),
        species=np.zeros(M, np.int32),
        lambda_guess=rng.standard_normal(3 * 6 * M),
    )


def test_checkpoint_roundtrip_and_previous_kept(tmp_path):
    write_checkpoint(tmp_path, _state(10))
    write_checkpoint(tmp_path, _state(20))
    assert (tmp_path / "checkpoint.h5").exists() and (tmp_path / "checkpoint.prev.h5").exists()
    assert not (tmp_path / "checkpoint.h5.tmp").exists()
    ck = load_checkpoint(tmp_path)
    s = _state(20)
    assert ck["step"] == 20 and ck["frames_written"] == 2 and ck["ts_type"] == "rk"
    assert ck["time"] == pytest.approx(2.0) and ck["L"] == 10.0 and ck["n_bodies"] == M
    np.testing.assert_array_equal(ck["q"], s["q"])
    np.testing.assert_array_equal(ck["lambda_guess"], s["lambda_guess"])
    assert "U_guess" not in ck
    g = np.random.default_rng()
    g.bit_generator.state = ck["rng_state"]  # the RNG continues exactly
    assert g.random() == np.random.default_rng(20).random()
    with h5py.File(tmp_path / "checkpoint.h5") as f:
        json.loads(f.attrs["rng_state"])
        assert f.attrs["format"] == "pyrmb-checkpoint"


@pytest.mark.parametrize("damage", ["truncate", "garbage", "bitflip", "missing"])
def test_corrupt_newest_checkpoint_falls_back(tmp_path, damage):
    write_checkpoint(tmp_path, _state(10))
    write_checkpoint(tmp_path, _state(20))
    p = tmp_path / "checkpoint.h5"
    if damage == "truncate":
        os.truncate(p, p.stat().st_size // 2)
    elif damage == "garbage":
        p.write_bytes(b"\0" * 100)
    elif damage == "bitflip":
        with h5py.File(p, "r+") as f:  # valid HDF5, wrong data: caught by the checksum
            f["q"][0, 0] += 1.0
    else:
        p.unlink()  # crash between the two renames
    with pytest.warns(RuntimeWarning, match="falling back"):
        ck = load_checkpoint(tmp_path)
    assert ck["step"] == 10 and ck["path"].endswith("checkpoint.prev.h5")


def test_no_loadable_checkpoint(tmp_path):
    with pytest.raises(UserError, match="-rmb_restart: no loadable checkpoint in"):
        load_checkpoint(tmp_path)
    write_checkpoint(tmp_path, _state(10))
    os.truncate(tmp_path / "checkpoint.h5", 200)
    with pytest.raises(UserError, match="no loadable checkpoint"):
        load_checkpoint(tmp_path)


@pytest.mark.parametrize("what", ["theta", "species", "rng_state", "frames_written", "dt"])
def test_checkpoint_missing_item_is_named(tmp_path, what):
    write_checkpoint(tmp_path, _state(10))
    with h5py.File(tmp_path / "checkpoint.h5", "r+") as f:
        if what in f:
            del f[what]
        else:
            del f.attrs[what]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(UserError, match=repr(what)):
            load_checkpoint(tmp_path)


def test_checkpoint_of_another_run_is_refused(tmp_path):
    write_checkpoint(tmp_path, _state(10))
    s = _state(10)
    ck = load_checkpoint(tmp_path, expect={"case": s["case"], "n_bodies": M, "L": 10.0})
    assert ck["step"] == 10
    with pytest.raises(UserError, match="different run: n_bodies = 5 there, 6 now"):
        load_checkpoint(tmp_path, expect={"n_bodies": 6})
    with pytest.raises(UserError, match="L = 10.0 there, 11.0 now"):
        load_checkpoint(tmp_path, expect={"L": 11.0})


def test_checkpoint_state_incomplete(tmp_path):
    s = _state(10)
    del s["rng_state"]
    with pytest.raises(ValueError, match="rng_state"):
        write_checkpoint(tmp_path, s)


def test_trajio_does_not_import_petsc():
    import subprocess
    import sys

    code = (
        "import sys, pyrmb.io, pyrmb.analysis.cli, pyrmb.analysis.plots; "
        "print(any(m.startswith(('petsc4py', 'mpi4py')) for m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=child_env()
    )
    assert out.stdout.strip() == "False"
    assert rmbio.FORMAT_VERSION == 1


def _guess_history(K, N=6 * M):
    rng = np.random.default_rng(K)
    return dict(
        guess_t=0.1 * np.arange(1.0, K + 1),
        guess_lambda=rng.standard_normal((K, N, 3)),
        guess_U=rng.standard_normal((K, M, 6)),
    )


def test_checkpoint_solutions_roundtrip_and_bad_ones_refused(tmp_path):
    s = dict(_state(10), **_guess_history(3))
    write_checkpoint(tmp_path, s)
    ck = load_checkpoint(tmp_path)
    for k in ("guess_t", "guess_lambda", "guess_U"):
        np.testing.assert_array_equal(ck[k], s[k])
    bad = dict(_state(10), **_guess_history(3))
    del bad["guess_U"]
    with pytest.raises(ValueError, match="all three or none"):
        write_checkpoint(tmp_path, bad)
    bad = dict(_state(10), **_guess_history(3))
    bad["guess_U"] = bad["guess_U"][:2]
    with pytest.raises(ValueError, match="do not match"):
        write_checkpoint(tmp_path, bad)
    with h5py.File(tmp_path / "checkpoint.h5", "r+") as f:  # a file written by other means
        del f["guess_t"]
        f.create_dataset("guess_t", data=np.array([0.3, 0.2, 0.1]))
        arrays = {k: f[k][()] for k in sorted(f.keys())}
        f.attrs["checksum"] = trajio_checksum(arrays)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(UserError, match="not increasing"):
            load_checkpoint(tmp_path)
