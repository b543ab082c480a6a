"""Reliability of ``campaign`` and ``sample`` (docs/reliability.md#campaigns-static-samples-and-number-lists).

- One rule for option words and number lists (pyrmb.option_text): a word is an option name by
  PETSc's own rule, checked against PETSc itself; seeds, volume fractions, body numbers and
  ``-rmb_shapes`` counts read their items with the same parsers; a negative seed is refused
  naming its option.
- ``sample`` refuses rows of other options in its folder (naming the old and new values), sets
  a cut last line of samples.csv aside before appending, never appends onto one, and stops
  cleanly on SIGTERM (exit 4, one line, continued by the same command) on 1 and 2 ranks.
- ``campaign`` refuses an output folder that cannot be made (one line, exit 2, nothing
  written) and reports an interrupted run by the step of its checkpoint (or says that it
  starts afresh).

The sample runs are tiny (sphere42 in a periodic box with -rmb_ewald_tol 1e-3); the campaign
ones are 3 free-space spheres.
"""

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from petsc4py import PETSc

from conftest import ROOT, child_env, run_pyrmb
from pyrmb.experiments import static_ensemble as st
from pyrmb import option_text
from pyrmb.cli.campaign import attempt, cli, local, plan
from pyrmb.cli.commands import sample as sample_cmd
from pyrmb.errors import UserError
from pyrmb.log import configure
from pyrmb.options import OPTIONS, read_config
from pyrmb.bodies.shapes import parse_species

#: Exit statuses (pyrmb.cli.campaign.cli and pyrmb.cli.commands.run).
BAD_INPUT, INTERRUPTED = 2, 4
#: Option names used to probe PETSc's reading of a word (removed again after each probe).
PROBE = "zz_reliability_probe"
CAMPAIGN_CASE = """-rmb_shapes sphere42:3
-rmb_mobility free
-rmb_dt 0.1
-rmb_steps 6
-rmb_mc_sweeps 10
"""
#: A tiny static sweep: 8 bodies at phi 0.05, Ewald tolerance 1e-3.
SAMPLE = ["sample", "-rmb_shapes", "sphere42:1", "-rmb_ewald_tol", "1e-3", "-rmb_sample_phi", "0.05"]


# ------------------------------------------------------------------------------ option words
def petsc_reads_as_value(word):
    """Whether PETSc takes `word` after an option name as that option's value."""
    opts = PETSc.Options()
    opts.insertString(f"-{PROBE} {word}")
    value = opts.getString(PROBE, None)
    opts.delValue(PROBE)
    if value != word:  # the word became an option itself: remove it again
        for name in (word[1:], word[2:]):
            if name and opts.hasName(name):
                opts.delValue(name)
    return value == word


#: Words beyond the exhaustive alphabet below: long spellings of inf/nan and exponents.
SPECIAL_WORDS = [
    "-infinity",
    "-Infinity,2",
    "-infinit",
    "-NaN",
    "-nan(1)",
    "-nan(x)y",
    "-nan(_1)_",
    "-nan(",
    "-1e3",
    "-.5e-3",
    "--1",
    "--x",
    "--inf",
    "-",
    "-\u00c4",
    "-\u00e91",
]


def test_option_words_follow_petscs_own_rule():
    """is_petsc_key agrees with PETSc on every word of up to 4 characters after the '-'.

    The alphabet holds digits, '.', ',', '_', the letters of 'inf'/'nan' and another letter,
    so it meets every branch of PetscOptionsValidKey ('-1,2', '-.5', '-inf', '-nan,1' are
    values; '-info'-like and '-nanx' are names).
    """
    words = list(SPECIAL_WORDS)
    for n in range(1, 5):
        words += ["-" + "".join(t) for t in itertools.product("1.,_infax", repeat=n)]
    wrong = [w for w in words if (not option_text.is_petsc_key(w)) != petsc_reads_as_value(w)]
    assert not wrong, wrong[:20]


def test_campaign_reads_negative_numbers_as_values():
    pairs = plan.parse_options(["-rmb_campaign_seeds", "-1,2", "-rmb_dt", "-inf", "-rmb_output", "c"])
    assert pairs == [("rmb_campaign_seeds", "-1,2"), ("rmb_dt", "-inf"), ("rmb_output", "c")]
    with pytest.raises(UserError, match=r"'-2' after the value of -rmb_campaign_seeds is not an option"):
        plan.parse_options(["-rmb_campaign_seeds", "1", "-2"])


@pytest.mark.parametrize(
    "flag, value",
    [("-rmb_campaign_seeds", "-1,2"), ("-rmb_campaign_seeds", "-3:2"), ("-rmb_campaign_phi", "-.1")],
)
def test_campaign_refuses_negative_seeds_and_phi_naming_the_option(tmp_path, capsys, flag, value):
    case = tmp_path / "tiny.opts"
    case.write_text(CAMPAIGN_CASE)
    d = tmp_path / "c"
    argv = [str(case), "-rmb_campaign_phi", "0.05", flag, value, "-rmb_output", str(d)]
    assert cli.main(argv) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"pyrmb campaign: error: {flag} {value}: "), err
    assert not d.exists()


def test_a_list_option_without_its_value_is_refused(tmp_path, capsys):
    case = tmp_path / "tiny.opts"
    case.write_text(CAMPAIGN_CASE)
    d = tmp_path / "c"
    assert (
        cli.main([str(case), "-rmb_campaign_phi", "0.05", "-rmb_campaign_seeds", "-rmb_output", str(d)]) == 2
    )
    err = capsys.readouterr().err
    assert "-rmb_campaign_seeds is given without a value" in err and err.count("\n") == 1
    assert not d.exists()


def test_negative_seeds_follow_rmb_seed():
    """A seed list allows exactly the seeds -rmb_seed allows (>= 0)."""
    with pytest.raises(UserError, match="-rmb_seed -1"):
        read_config({"rmb_seed": "-1"})
    assert option_text.parse_seeds("0:2") == [0, 1, 2]
    for text in ("-1", "-1,2", "-2:3", "1,-0:-0,-1"):
        with pytest.raises(ValueError, match="negative seed"):
            option_text.parse_seeds(text)


# ------------------------------------------------------------------------------ number lists
#: Integer items and whether the one rule takes them.
INTEGER_ITEMS = {"7": 7, " 8 ": 8, "+9": 9, "1_0": None, "3.0": None, "0x10": None, "": None, "٣": None}


@pytest.mark.parametrize("item, value", INTEGER_ITEMS.items())
def test_every_integer_list_reads_its_items_alike(item, value):
    """Seeds, -rmb_sample_M and the counts of -rmb_shapes: one item rule."""
    readers = {
        "seeds": lambda w: option_text.parse_seeds(w)[0],
        "M": lambda w: option_text.parse_int_list(w)[0],
        "shape count": lambda w: parse_species(f"sphere42:{w}")[1][0],
    }
    for name, read in readers.items():
        if value is None:
            with pytest.raises((ValueError, UserError)):
                read(item)
        else:
            assert read(item) == value, name


@pytest.mark.parametrize("item", ["0.1_0", "1e", "0x0.1p0", ".", "0.1.2"])
def test_phi_lists_take_only_decimal_numbers(item):
    with pytest.raises(ValueError, match="not a number"):
        option_text.parse_phi_list(item, 0.55)
    with pytest.raises(UserError, match=f"-rmb_campaign_phi {item}: "):
        plan.parse_phi_list(item)


# ------------------------------------------------------------------------------ samples.csv
ROW = dict(
    phi=0.05,
    M=8,
    seed=1,
    L=9.2,
    U0=0.03,
    U_St=0.05,
    U_sed=0.025,
    U_over_U0=0.83,
    U_over_USt=0.5,
    iterations=7,
    residual=1e-6,
    seconds=0.2,
)


def data_lines(path):
    return [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")][1:]


def test_a_cut_last_line_is_set_aside_before_appending(tmp_path):
    path = str(tmp_path / "samples.csv")
    st.append_sample(path, ROW, "head", {"rmb_eta": 1.0})
    st.append_sample(path, dict(ROW, seed=2), "head", {"rmb_eta": 1.0})
    whole = Path(path).read_bytes()
    Path(path).write_bytes(whole[:-15])  # the second row cut mid-line
    cut = whole[whole.rstrip(b"\n").rfind(b"\n") + 1 : -15]
    f = st.read_sample_file(path)
    assert [r["seed"] for r in f.rows] == [1] and f.tail == cut
    with pytest.raises(ValueError, match="no line end"):  # never appended onto
        st.append_sample(path, dict(ROW, seed=3), "head")
    aside = st.repair_samples(path, f)
    assert aside == path + ".partial1" and Path(aside).read_bytes() == cut
    st.append_sample(path, dict(ROW, seed=2), "head")
    rows = data_lines(path)
    assert [ln.split(",")[2] for ln in rows] == ["1", "2"]
    assert all(len(ln.split(",")) == len(st.SAMPLE_FIELDS) for ln in rows)
    assert st.read_sample_file(path).case == {"rmb_eta": 1.0}
    # a second cut goes to the next free name
    Path(path).write_bytes(Path(path).read_bytes()[:-3])
    assert st.repair_samples(path, st.read_sample_file(path)) == path + ".partial2"


def test_a_damaged_complete_row_is_refused_naming_the_line(tmp_path):
    path = tmp_path / "samples.csv"
    st.append_sample(str(path), ROW, "head")
    text = path.read_text()
    row = text.splitlines()[-1]
    glued = row[:20] + row  # a row appended onto a cut one (as pyrmb did before)
    path.write_text(text + glued + "\n")
    fields = len(glued.split(","))
    with pytest.raises(ValueError, match=rf"samples.csv:4: a row of {fields} fields, 12 expected"):
        st.read_samples(str(path))
    path.write_text(text + row.replace("0.83", "x.83") + "\n")
    with pytest.raises(ValueError, match=r"samples.csv:4: 'x.83' is not a number"):
        st.read_samples(str(path))


def test_every_option_is_either_a_result_or_neutral_for_sample():
    names = {o.name for o in OPTIONS}
    result, neutral = set(sample_cmd.SAMPLE_RESULT_OPTIONS), set(sample_cmd.SAMPLE_NEUTRAL_OPTIONS)
    neutral |= {n for n in names if n.startswith(sample_cmd.NEUTRAL_PREFIXES)}
    assert not result & neutral
    assert result | neutral == names, sorted(names - result - neutral)


def test_case_record_names_every_changed_option():
    base = sample_cmd.case_record(read_config({}), {"mob_ksp_type": "gmres", "mob_ksp_monitor": ""})
    other = sample_cmd.case_record(
        read_config({"rmb_eta": "2", "rmb_ewald_tol": "1e-4", "rmb_quiet": "1"}),
        {"mob_ksp_type": "gmres", "mob_ksp_rtol": "1e-6", "dyn_ts_type": "rk"},
    )
    assert "mob_ksp_monitor" not in base and "dyn_ts_type" not in other
    assert sample_cmd.case_differences(base, other) == [
        "-mob_ksp_rtol (unset) there, 1e-06 here",
        "-rmb_eta 1.0 there, 2.0 here",
        "-rmb_ewald_tol 1e-06 there, 0.0001 here",
    ]
    # the same values written differently are the same case
    again = sample_cmd.case_record(
        read_config({"rmb_eta": "2.0", "rmb_ewald_tol": "0.0001"}), {"mob_ksp_rtol": "1.0e-6"}
    )
    assert sample_cmd.case_differences(other, dict(again, mob_ksp_type="gmres")) == []


def test_case_record_holds_the_digest_of_every_body_file(tmp_path):
    vertex = tmp_path / "body.vertex"
    tetrahedron = "0 0 0\n0.8 0 0\n0 0.8 0\n0 0 0.8\n"
    vertex.write_text("4\n" + tetrahedron)
    shapes, _ = parse_species(f"{vertex}:1")
    before = sample_cmd.case_record(read_config({}), {}, shapes)
    vertex.write_text("4\n" + tetrahedron.replace("0.8", "1.2"))  # edited under the same path
    shapes, _ = parse_species(f"{vertex}:1")
    (diff,) = sample_cmd.case_differences(before, sample_cmd.case_record(read_config({}), {}, shapes))
    assert diff.startswith(f"the shape file {vertex}: sha256 ") and " there, sha256 " in diff


def sample(out, seeds, *extra, n=1):
    return run_pyrmb(
        [*SAMPLE, "-rmb_sample_M", "8", "-rmb_sample_seeds", seeds, "-rmb_sample_output", str(out), *extra],
        n=n,
    )


def test_sample_refuses_rows_of_other_options_and_repairs_a_cut_row(tmp_path):
    out = tmp_path / "s"
    first = sample(out, "1")
    assert first.returncode == 0, first.stderr
    path = out / "samples.csv"
    before = path.read_bytes()
    for extra, said in (
        (["-rmb_eta", "2"], "-rmb_eta 1.0 there, 2.0 here"),
        (["-mob_ksp_rtol", "1e-4"], "-mob_ksp_rtol (unset) there, 0.0001 here"),
    ):
        proc = sample(out, "1:2", *extra)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == BAD_INPUT and len(lines) == 1, proc.stderr
        assert lines[0].startswith(f"pyrmb sample: error: -rmb_sample_output {out}: ") and said in lines[0]
        assert path.read_bytes() == before
    path.write_bytes(before[:-9])  # the row of seed 1 cut mid-line
    proc = sample(out, "1:2", "-rmb_quiet", "-mob_ksp_converged_reason")  # options that change no row
    assert proc.returncode == 0, proc.stderr
    assert f"set aside in {path}.partial1" in proc.stderr
    assert (out / "samples.csv.partial1").read_bytes() == before[before.rstrip(b"\n").rfind(b"\n") + 1 : -9]
    rows = data_lines(path)
    assert sorted(ln.split(",")[2] for ln in rows) == ["1", "2"]
    assert all(len(ln.split(",")) == len(st.SAMPLE_FIELDS) for ln in rows)
    again = rows[[ln.split(",")[2] for ln in rows].index("1")].split(",")
    assert again[:-1] == data_lines_of(before)[0].split(",")[:-1]  # the same row but its wall time


def data_lines_of(data):
    return [ln for ln in data.decode().splitlines() if ln and not ln.startswith("#")][1:]


# ------------------------------------------------------------------------------ sample and SIGTERM
#: Seeds of the interrupted sweep: enough that it is still solving when the signal comes.
N_SEEDS = 16


@pytest.mark.parametrize("n", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_sample_stops_on_sigterm_and_the_same_command_continues(tmp_path, n):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "pyrmb", *SAMPLE, "-rmb_sample_M", "8", "-rmb_sample_seeds", f"1:{N_SEEDS}"]
    cmd += ["-rmb_sample_output", str(out)]
    if n > 1:
        cmd = ["mpirun", "-n", str(n), "--oversubscribe"] + cmd
    env = child_env(NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    path = out / "samples.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if path.exists() and len(data_lines(path)) >= 1:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        raise AssertionError(f"the sweep ended before it could be interrupted: {proc.communicate()}")
    for pid in [proc.pid] if n == 1 else local.children(proc.pid):  # every rank, as a batch system
        os.kill(pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == INTERRUPTED, stdout + stderr
    said = [ln for ln in stdout.splitlines() if "interrupted by signal" in ln]
    assert len(said) == 1 and "repeat the same command to continue" in said[0], stdout
    done = data_lines(path)
    assert 1 <= len(done) < N_SEEDS and f"{len(done)} of the sweep's {N_SEEDS} rows are in {path}" in said[0]
    assert all(len(ln.split(",")) == len(st.SAMPLE_FIELDS) for ln in done)
    (next_seed,) = re.findall(r"next: phi 0.05, M 8, seed (\d+)\)", said[0])
    assert next_seed not in {ln.split(",")[2] for ln in done}
    assert (out / "summary.csv").is_file()  # the tables of the rows so far
    again = run_pyrmb([*cmd[cmd.index("sample") :]], n=n)
    assert again.returncode == 0, again.stderr
    assert f"{N_SEEDS - len(done)} configurations to solve, {len(done)} already in" in again.stdout
    rows = data_lines(path)
    assert sorted(int(ln.split(",")[2]) for ln in rows) == list(range(1, N_SEEDS + 1))
    assert [ln.split(",")[:-1] for ln in rows[: len(done)]] == [ln.split(",")[:-1] for ln in done]


# ------------------------------------------------------------------------------ campaign folder
def campaign_argv(tmp_path, d):
    case = tmp_path / "tiny.opts"
    case.write_text(CAMPAIGN_CASE)
    return [str(case), "-rmb_campaign_phi", "0.05", "-rmb_output", str(d)]


def test_campaign_output_under_a_file_is_one_line(tmp_path, capsys):
    afile = tmp_path / "afile.txt"
    afile.write_text("mine\n")
    for d in (afile / "c", afile):
        assert cli.main(campaign_argv(tmp_path, d)) == BAD_INPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"pyrmb campaign: error: -rmb_output {d}: "), err
        assert "a file, not a folder" in err
    assert afile.read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt", "tiny.opts"]


def test_campaign_output_that_cannot_be_made_is_one_line(tmp_path, capsys):
    d = Path(f"/proc/pyrmb_test_{os.getpid()}/c")  # /proc takes no new folders
    assert cli.main(campaign_argv(tmp_path, d)) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"pyrmb campaign: error: -rmb_output {d}: cannot make"), (
        err
    )
    assert not d.parent.exists()


# ------------------------------------------------------------------------------ campaign reports
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A tiny run folder whose checkpoint is at step 3 (free space, 3 spheres)."""
    folder = tmp_path_factory.mktemp("run") / "phi0.05_seed1"
    args = ["run", "-rmb_shapes", "sphere42:3", "-rmb_mobility", "free", "-rmb_phi", "0.05"]
    args += ["-rmb_dt", "0.1", "-rmb_steps", "3", "-rmb_mc_sweeps", "10", "-rmb_plots", "0", "-rmb_quiet"]
    run_pyrmb([*args, "-rmb_output", str(folder)], check=True)
    return folder


def interrupted_report(d, folder_name, capsys):
    """Let a LocalRunner record run 0 as ended by SIGTERM (exit 4); (record, report lines)."""
    rec = {
        "id": f"tiny/{folder_name}",
        "case": "tiny",
        "folder": f"tiny/{folder_name}",
        "log": f"tiny/{folder_name}/run.1.log",
        "status": "running",
        "attempts": 1,
        "failures": [],
        "step": 0,
        "steps_total": 10,
        "wall_seconds": 0.0,
    }
    (d / rec["log"]).write_text("step      2  t/t_s  0.2  dt/t_s 0.1  GMRES its 0  1.0 ms/step  ETA 1 s\n")
    runner = local.LocalRunner(d, {"runs": [rec]}, 1, 1, 2, "mpirun", False)
    runner.stop_signal = signal.SIGTERM
    runner.running[0] = (None, open(os.devnull, "w"), time.monotonic())
    configure("campaign", replace=False)  # as cli.main does: the lines go to stdout
    capsys.readouterr()
    assert runner._finish(0, INTERRUPTED) == "interrupted"
    return rec, capsys.readouterr().out.splitlines()


def test_an_interrupted_run_is_reported_at_its_checkpoint_step(finished_run, tmp_path, capsys):
    d = tmp_path / "c"
    (d / "tiny").mkdir(parents=True)
    os.symlink(finished_run, d / "tiny" / finished_run.name)
    rec, lines = interrupted_report(d, finished_run.name, capsys)
    assert attempt.checkpoint_step(finished_run) == 3
    assert rec["step"] == 3  # the checkpoint's step, not the progress line's 2
    (line,) = lines
    assert "checkpoint is at step 3" in line and "continues from there" in line and "step 2" not in line


def test_an_interrupted_run_without_checkpoint_starts_afresh(tmp_path, capsys):
    d = tmp_path / "c"
    (d / "tiny" / "phi0.05_seed2").mkdir(parents=True)
    rec, lines = interrupted_report(d, "phi0.05_seed2", capsys)
    assert rec["step"] == 0
    (line,) = lines
    assert "starts afresh" in line and "continues" not in line and "checkpoint is at" not in line


@pytest.mark.parametrize("key, value", [("id", None), ("log", 1), ("attempts", "2"), ("interrupted", 0)])
def test_a_run_record_of_wrong_types_is_a_corrupt_campaign_file(tmp_path, key, value):
    """campaign.json whose run record has a key of the wrong type: one error at load, not later."""
    import json

    from pyrmb.cli.campaign import state as campaign_state

    good = {k: None for k in campaign_state.RUN_KEYS}
    good.update(id="c/phi0.1_seed1", case="c", phi=0.1, seed=1, folder="c/phi0.1_seed1", options=[])
    good.update(steps_total=10, t_end=1.0, status="pending", attempts=0, failures=[], interrupted=False)
    doc = {
        "format": campaign_state.FORMAT,
        "format_version": campaign_state.FORMAT_VERSION,
        "expansion": {},
        "runs": [good],
    }
    (tmp_path / campaign_state.STATE_NAME).write_text(json.dumps(doc))
    assert campaign_state.load_state(tmp_path)["runs"][0]["id"] == "c/phi0.1_seed1"
    doc["runs"][0] = dict(good, **{key: value})
    (tmp_path / campaign_state.STATE_NAME).write_text(json.dumps(doc))
    with pytest.raises(UserError, match=f"run 0 has {key} = "):
        campaign_state.load_state(tmp_path)
