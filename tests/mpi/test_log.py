"""The rank-aware logger (pyrmb.log): rank 0 writes messages to stdout, warnings to stderr."""

import logging
import subprocess
import sys

import pytest

from conftest import child_env
from pyrmb.log import ALL_RANKS, LOGGER_NAME, configure

#: A script run under mpirun -n 2: a library module's message, a warning, an all-ranks line.
SCRIPT = """
import logging
from mpi4py import MPI
from pyrmb.log import ALL_RANKS, configure
rank = MPI.COMM_WORLD.rank
configure("demo", rank)
log = logging.getLogger("pyrmb.bodies.packing.equilibrium")
log.info("library message")
log.warning("careful")
log.info(f"rank {rank} speaks", extra=ALL_RANKS)
"""


@pytest.fixture(autouse=True)
def _restore_logger():
    """Each test's set-up of the pyrmb logger is undone after it (tests share the process)."""
    logger = logging.getLogger(LOGGER_NAME)
    before = list(logger.handlers), logger.level, logger.propagate
    yield
    logger.handlers[:] = before[0]
    logger.setLevel(before[1])
    logger.propagate = before[2]


def _tagged(cmd, tmp_path):
    """Run cmd under mpirun -n 2 --tag-output: {(rank, stream): [lines]} and the exit status."""
    env = child_env(NUMBA_NUM_THREADS="1")
    proc = subprocess.run(
        ["mpirun", "-n", "2", "--oversubscribe", "--tag-output"] + cmd,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )
    lines = {}
    for text in (proc.stdout, proc.stderr):
        for line in text.splitlines():
            if not line.startswith("[") or "]<std" not in line:
                continue  # mpirun's own lines
            tag, _, body = line.partition(">:")
            rank = int(tag.split(",")[1].split("]")[0])
            stream = tag.rsplit("<", 1)[1]
            lines.setdefault((rank, stream), []).append(body)
    return lines, proc


def test_library_message_once_under_two_ranks(tmp_path):
    lines, proc = _tagged([sys.executable, "-c", SCRIPT], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert lines[(0, "stdout")] == ["library message", "rank 0 speaks"]
    assert lines[(0, "stderr")] == ["pyrmb demo: warning: careful"]
    assert lines[(1, "stdout")] == ["rank 1 speaks"]  # only the all-ranks record
    assert (1, "stderr") not in lines


def test_command_output_and_warning_from_rank_zero_only(tmp_path):
    out = tmp_path / "init"
    lines, proc = _tagged(
        [
            sys.executable,
            "-m",
            "pyrmb",
            "init",
            "-rmb_shapes",
            "sphere42:4",
            "-rmb_phi",
            "0.05",
            "-rmb_output",
            str(out),
            "-mob_ksp_rtoll",
            "1",
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    stdout = lines[(0, "stdout")]
    assert len(stdout) == 2 and stdout[0].startswith("# Monte Carlo: 4 bodies")
    assert stdout[1].startswith("# box side L = ") and f"wrote {out}/initial.txt" in stdout[1]
    assert lines[(0, "stderr")] == [
        "pyrmb init: warning: option -mob_ksp_rtoll 1 was not used by 'init' (did you mean -mob_ksp_rtol?)"
    ]
    assert not [k for k in lines if k[0] == 1]
    assert (out / "initial.txt").is_file()


def test_without_mpi_the_process_is_rank_zero(capsys, monkeypatch):
    for name in ("OMPI_COMM_WORLD_RANK", "PMI_RANK"):
        monkeypatch.delenv(name, raising=False)
    configure("analyze")
    log = logging.getLogger("pyrmb.analysis.cli")
    text = "case  runs\n----  ----\nα ± 0.1"
    log.info(text)
    log.info("")
    log.warning("few frames")
    log.error("python -m pyrmb analyze: error: no runs")
    out, err = capsys.readouterr()
    print(text)
    print("")
    assert out == capsys.readouterr().out  # byte for byte what print writes
    assert err == "pyrmb analyze: warning: few frames\npython -m pyrmb analyze: error: no runs\n"


def test_launcher_rank_silences_other_ranks(capsys, monkeypatch):
    monkeypatch.delenv("OMPI_COMM_WORLD_RANK", raising=False)
    monkeypatch.setenv("PMI_RANK", "1")
    configure("campaign")
    log = logging.getLogger("pyrmb.cli.campaign.local")
    log.info("not on rank 1")
    log.warning("nor this")
    log.error("this rank's own error", extra=ALL_RANKS)
    out, err = capsys.readouterr()
    assert out == "" and err == "this rank's own error\n"
    configure("campaign", rank=0)  # an explicit rank wins
    log.info("rank 0")
    assert capsys.readouterr().out == "rank 0\n"


def test_a_command_run_by_another_keeps_its_set_up(capsys, monkeypatch):
    """The command main runs analyze and plot in its process: its warnings still name main."""
    monkeypatch.delenv("OMPI_COMM_WORLD_RANK", raising=False)
    monkeypatch.delenv("PMI_RANK", raising=False)
    configure("main", rank=0)
    configure("analyze", replace=False)
    logging.getLogger("pyrmb.cli.app").warning("option -x was not used by 'main'")
    assert capsys.readouterr().err == "pyrmb main: warning: option -x was not used by 'main'\n"
    configure("analyze")  # the entry point's set-up replaces
    logging.getLogger("pyrmb.cli.app").warning("w")
    assert capsys.readouterr().err == "pyrmb analyze: warning: w\n"
