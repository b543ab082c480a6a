"""bench step times exactly the run definitions: its reading of runs/*.opts."""

import dataclasses
import subprocess
import sys

import pytest
from petsc4py import PETSc

from conftest import child_env

from pyrmb.cli.commands.bench_step import CASES, IGNORED, read_run_file, runs_dir
from pyrmb.options import read_config


@pytest.mark.parametrize("fname", sorted({c[1] for c in CASES}))
def test_run_file_values_are_those_petsc_reads(fname):
    path = f"{runs_dir()}/{fname}"
    rmb, mob = read_run_file(path)
    opts = PETSc.Options()
    before = set(opts.getAll())
    opts.insertString(f"-options_file {path}")
    try:
        every = opts.getAll()
        petsc = {k: v for k, v in every.items() if k not in before}
        config = read_config(petsc)
        expected = {
            f.name: getattr(config, f.name)
            for f in dataclasses.fields(config)
            if f"rmb_{f.name}" in petsc and f.name not in IGNORED
        }
        assert rmb == expected
        assert mob == {k: v for k, v in petsc.items() if k.startswith("mob_")}
        assert mob["mob_ksp_rtol"] == "1e-5" and rmb["ewald_tol"] == 1e-4
    finally:
        for k in set(opts.getAll()) - before:
            opts.delValue(k)


def test_a_missing_state_file_is_named_as_the_bench_flag(tmp_path):
    missing = tmp_path / "no_state.txt"
    cmd = [sys.executable, "-m", "pyrmb", "bench", "step", "--cases", "sphere0.1", "--state", str(missing)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=child_env())
    assert res.returncode == 2
    lines = [line for line in res.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and "--state" in lines[0] and str(missing) in lines[0], res.stderr
    assert "-rmb_config" not in res.stderr
