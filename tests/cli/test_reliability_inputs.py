"""Bad input files and output paths (docs/reliability.md#input-files-and-output-folders): one clean line, nothing left behind.

- a vertex file holds exactly the blobs its header counts, no two at one position;
- an options file that is not text, or holds a line PETSc cannot read, is refused before PETSc
  starts, naming the file and the line (run, solver presets, campaign cases);
- ``analyze`` and ``plot`` check their output folder before any work, and their errors start
  ``pyrmb COMMAND: error:`` on one line;
- a run that fails its input checks leaves no output folder behind.

In-process where the property allows; the command-line tests use tiny inputs that fail before
any solve (1 rank, and 2 ranks once per mechanism).
"""

import os

import numpy as np
import pytest

from conftest import run_pyrmb
from pyrmb.analysis import cli as analysis_cli
from pyrmb.analysis.synthetic import write_synthetic_run
from pyrmb.cli.campaign import plan as campaign_plan
from pyrmb.bodies.configuration import read_configuration
from pyrmb.errors import UserError
from pyrmb.option_text import options_file_problem, read_options_file
from pyrmb.solve.presets import read_preset
from pyrmb.bodies.shapes import Shape, load_shape, read_vertex_file
from test_faults import assert_clean_error

RANKS = [1, pytest.param(2, marks=pytest.mark.mpi)]
#: Four blobs, not on one line, the header giving the blob spacing s (so a = s/2).
TETRA = ["1 0 0", "0 1 0", "0 0 1", "-1 -1 -1"]
#: Random bytes that are not UTF-8 (0xff never is), with a line break before them.
NOT_TEXT = b"-rmb_phi 0.1\n\xff\xfe\x00\x8c garbage\n"
#: A tiny periodic run that gets past the option checks: 8 spheres, a loose Ewald tolerance.
RUN = ["run", "-rmb_shapes", "sphere42:8", "-rmb_phi", "0.1", "-rmb_steps", "1", "-rmb_ewald_tol", "1e-3"]


def vertex(tmp_path, header, rows, name="body.vertex"):
    path = tmp_path / name
    path.write_text("\n".join([header, *rows]) + "\n")
    return str(path)


# ------------------------------------------------------------------ 6. header count
@pytest.mark.parametrize("rows", [TETRA + ["2 2 2"], TETRA[:3]], ids=["more lines", "fewer lines"])
def test_vertex_file_header_count_must_match_its_lines(tmp_path, rows):
    path = vertex(tmp_path, "4 0.5", rows)
    with pytest.raises(UserError) as err:
        read_vertex_file(path)
    message = str(err.value)
    assert path in message and "says 4 blobs" in message and f"found {len(rows)} blob lines" in message
    assert "\n" not in message


def test_vertex_file_line_with_more_than_three_numbers_is_refused(tmp_path):
    path = vertex(tmp_path, "4 0.5", TETRA[:3] + ["-1 -1 -1 7"])
    with pytest.raises(UserError, match=rf"{path}:5: malformed blob line '-1 -1 -1 7'"):
        read_vertex_file(path)


def test_vertex_file_with_comments_and_blank_lines_keeps_every_blob(tmp_path):
    path = vertex(tmp_path, "# a body\n4 0.5", ["", TETRA[0] + "  # first", *TETRA[1:], ""])
    shape = read_vertex_file(path)
    r = np.array([[float(x) for x in row.split()] for row in TETRA])
    assert shape.n_blobs == 4 and np.allclose(shape.r_ref, r - r.mean(axis=0)) and shape.a == 0.25


# ------------------------------------------------------------------ 7. blobs at one position
def test_two_blobs_at_one_position_named_when_read(tmp_path):
    path = vertex(tmp_path, "5 0.5", TETRA + ["0 1.0 0"])  # line 6 repeats line 3
    with pytest.raises(
        UserError, match=rf"vertex file '{path}': lines 3 and 6 put two blobs at one position"
    ):
        read_vertex_file(path)


def test_singular_body_mobility_is_an_input_error():
    """A body whose blob mobility cannot be inverted (made without the reader's checks): UserError."""
    r = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1]])
    shape = Shape("pair", r - r.mean(axis=0), 0.25, 1.0, "generic", 2.0, source="/x/pair.vertex")
    with pytest.raises(
        UserError, match=r"shape 'pair' \(/x/pair.vertex\): its mobility matrix cannot be inverted"
    ):
        shape.factors
    assert np.all(np.isfinite(load_shape("sphere42").factors["N"]))  # a real body still is


@pytest.mark.parametrize("n", RANKS)
def test_run_with_blobs_at_one_position(tmp_path, n):
    path = vertex(tmp_path, "5 0.5", TETRA + ["1 0 0"])
    out = tmp_path / "out"
    args = [
        "run",
        "-rmb_shapes",
        f"{path}:8",
        "-rmb_phi",
        "0.05",
        "-rmb_mobility",
        "free",
        "-rmb_output",
        str(out),
    ]
    proc = run_pyrmb(args, n=n, timeout=120)
    assert_clean_error(proc, "run", f"vertex file '{path}': lines 2 and 6 put two blobs at one position")
    assert not out.exists()


# ------------------------------------------------------------------ 8. options files
def test_options_file_of_random_bytes_named_with_its_line(tmp_path):
    path = tmp_path / "junk.opts"
    path.write_bytes(NOT_TEXT)
    problem = options_file_problem(["-options_file", str(path)])
    assert problem == f"{path}:2: byte 0xff is not UTF-8 text: not a text options file"
    for reader in (read_options_file, read_preset, campaign_plan.read_options_file):
        with pytest.raises(UserError, match=f"{path}:2: byte 0xff"):
            reader(str(path))


@pytest.mark.parametrize(
    "text,message",
    [
        ("-rmb_phi 0.1\n0.1\n", ":2: '0.1' is not an option name"),
        ("-rmb_phi 0.1 -rmb_seed 2\n", ":1: '-rmb_phi 0.1 -rmb_seed 2': more than one value"),
        ("-rmb_phi -rmb_seed\n", ":1: '-rmb_phi -rmb_seed': two options on one line"),
        ('-rmb_output "a b"\n', ":1: '-rmb_output \"a b\"': quotes are not allowed"),
        ("-rmb_phi 0.1\x0c\n", ":1: control character 0x0c"),
        ("-rmb_quiet\n-options_file\n", ":2: -options_file needs a file name"),
    ],
)
def test_options_file_lines_petsc_cannot_read(tmp_path, text, message):
    path = tmp_path / "bad.opts"
    path.write_text(text)
    problem = options_file_problem(["-options_file", str(path)])
    assert problem.startswith(f"{path}{message}") and "\n" not in problem, problem


def test_options_file_reading_is_petscs(tmp_path):
    """What the reader accepts, PETSc reads to the same options (values like -1e-3 and -inf too)."""
    from petsc4py import PETSc

    path = tmp_path / "ok.opts"
    path.write_text("-a 1\n  -b\t-1e-3 # c\n--c\n-d -inf\nalias -e -a\n\n# only a comment\n-f x\r\n")
    entries = read_options_file(str(path))
    assert [(k, name, v) for k, name, v in entries] == [
        (1, "-a", "1"),
        (2, "-b", "-1e-3"),
        (3, "-c", None),
        (4, "-d", "-inf"),
        (8, "-f", "x"),
    ]
    opts = PETSc.Options().create()
    try:
        opts.insertString(f"-options_file {path}")
        assert opts.getAll() == {name[1:]: v for _, name, v in entries}
    finally:
        opts.destroy()


#: 2 ranks in ./rmb.sh slow: an options file refused on 2 ranks is
#: tests/cli/test_faults.py::test_non_finite_in_files[2] (the same reader on every rank).
@pytest.mark.parametrize("n", [1, pytest.param(2, marks=[pytest.mark.mpi, pytest.mark.slow])])
def test_run_with_an_options_file_of_random_bytes(tmp_path, n):
    path = tmp_path / "junk.opts"
    path.write_bytes(NOT_TEXT)
    proc = run_pyrmb(
        ["run", "-options_file", str(path), "-rmb_output", str(tmp_path / "out")], n=n, timeout=60
    )
    assert_clean_error(proc, "run", f"{path}:2: byte 0xff is not UTF-8 text")


def test_run_with_an_options_file_line_holding_only_a_value(tmp_path):
    path = tmp_path / "value.opts"
    path.write_text("-rmb_shapes sphere42:8\n0.1\n")
    proc = run_pyrmb(["run", "-options_file", str(path), "-rmb_output", str(tmp_path / "out")], timeout=60)
    assert_clean_error(proc, "run", f"{path}:2: '0.1' is not an option name")
    assert not (tmp_path / "out").exists()


def test_campaign_case_file_of_random_bytes(tmp_path):
    path = tmp_path / "junk.opts"
    path.write_bytes(NOT_TEXT)
    inv = campaign_plan.parse_command_line([str(path), "-rmb_output", str(tmp_path / "c")])
    with pytest.raises(UserError, match=f"{path}:2: byte 0xff is not UTF-8 text"):
        campaign_plan.build_plan(inv)


# ------------------------------------------------------------------ 9. analysis output paths
@pytest.fixture
def one_run(tmp_path):
    write_synthetic_run(tmp_path / "runs" / "seed0", M=8, T=20, L=10.0, seed=0, phi=0.03)
    return str(tmp_path / "runs")


@pytest.mark.parametrize("command", ["analyze", "plot"])
@pytest.mark.parametrize("where", ["a file", "below a file", "unmakeable"])
def test_analysis_output_checked_before_any_work(one_run, tmp_path, capsys, monkeypatch, command, where):
    blocker = tmp_path / "afile.txt"
    blocker.write_text("x")
    out, reason = {
        "a file": (blocker, "is a file, not a folder"),
        "below a file": (blocker / "c", f"{blocker} is a file, not a folder"),
        "unmakeable": ("/proc/c16", "cannot create it in /proc (No such file or directory)"),
    }[where]
    if where == "unmakeable" and not os.path.isdir("/proc/self"):
        pytest.fail("this test needs /proc (Linux)")

    def no_work(*args, **kwargs):
        raise AssertionError("the runs were analysed before the output folder was checked")

    monkeypatch.setattr("pyrmb.analysis.case_analysis.analyze_folders", no_work)
    main = {"analyze": analysis_cli.main_analyze, "plot": analysis_cli.main_plot}[command]
    assert main([one_run, "-o", str(out), "--no-pair"]) == 2
    err = capsys.readouterr().err
    assert err == f"pyrmb {command}: error: -o {out}: {reason}\n"
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("command", ["analyze", "plot"])
def test_analysis_errors_say_pyrmb_command(tmp_path, capsys, command):
    main = {"analyze": analysis_cli.main_analyze, "plot": analysis_cli.main_plot}[command]
    assert main([str(tmp_path / "nothing-here"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pyrmb {command}: error: ") and err.count("\n") == 1, err
    # argparse's own errors too: one line, not the usage and a line of its own
    assert main([str(tmp_path), "--bins", "x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pyrmb {command}: error: argument --bins: invalid int value: 'x'")
    assert err.count("\n") == 1, err


# ------------------------------------------------------------------ 12. nothing left behind
def test_config_given_a_folder(tmp_path):
    with pytest.raises(UserError, match=rf"-rmb_config {tmp_path}: is a folder, not a configuration file"):
        read_configuration(str(tmp_path))


@pytest.mark.parametrize(
    "extra,message",
    [
        (["-rmb_phi", "0"], "give the volume fraction -rmb_phi"),
        (["-rmb_config", "{bad}"], "{bad}:1: expected 8 fields"),
        (["-rmb_force", "0,0,0"], "-rmb_force 0,0,0: the reference speed U0"),
        (["-rmb_restart"], "-rmb_restart: -rmb_output {out} is no folder, so there is no run to continue"),
    ],
    ids=["phi 0", "bad configuration", "zero force", "restart into nothing"],
)
def test_failed_input_checks_leave_no_output_folder(tmp_path, extra, message):
    """The folders the run made are gone; a folder that was there before stays (phi 0 case)."""
    bad = tmp_path / "bad.txt"
    bad.write_text("sphere42 0 0 0 1 0 0\n")
    kept = extra == ["-rmb_phi", "0"]
    if kept:
        (tmp_path / "new").mkdir()
    out = tmp_path / "new" / "out"
    extra = [w.format(bad=bad) for w in extra]
    proc = run_pyrmb(RUN + extra + ["-rmb_output", str(out)], timeout=120)
    assert_clean_error(proc, "run", message.format(bad=bad, out=out))
    assert not out.exists() and (tmp_path / "new").exists() == kept


@pytest.mark.mpi
def test_failed_input_checks_leave_no_output_folder_on_two_ranks(tmp_path):
    out = tmp_path / "out"
    proc = run_pyrmb(RUN + ["-rmb_shapes", "nope:3", "-rmb_output", str(out)], n=2, timeout=120)
    assert_clean_error(proc, "run", "unknown shape 'nope'")
    assert not out.exists()
