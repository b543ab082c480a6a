"""The Python API (docs/usage.md#python): the README's example, and the command line's run.

- The fenced ``python`` block of the README runs as it is, from an empty folder, writes its run
  folder there and prints the analysis table.
- A run made through ``pyrmb.System``/``pyrmb.Simulation`` records its options; ``python -m pyrmb
  run`` with those options gives the same frames bit for bit (same Monte Carlo start, mobility,
  steric forces and time steps), so the API is the command line's physics, not a second copy.
- A cadence in t_s is a time: the observer sees the multiples of it, whatever dt.
"""

import os
import re
import subprocess
import sys

import h5py
import numpy as np
import pytest

from conftest import ROOT, child_env, run_pyrmb

FIELDS = ("step", "time", "q", "theta", "u", "omega", "iterations", "residual")


def readme_example():
    text = open(os.path.join(ROOT, "README.md")).read()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1, "the README shows exactly one python example"
    return blocks[0]


def frames(folder):
    with h5py.File(os.path.join(folder, "trajectory.h5"), "r") as f:
        return {k: f["frames"][k][()] for k in FIELDS}, f.attrs["options"]


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    """The README's example, run exactly as written in an empty folder."""
    cwd = tmp_path_factory.mktemp("readme")
    code = readme_example()
    assert len(code.strip().splitlines()) <= 20
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300, env=child_env()
    )
    assert proc.returncode == 0, proc.stderr
    return cwd, proc


def test_readme_example_runs_as_written(example_run):
    cwd, proc = example_run
    out = cwd / "out" / "api"
    assert (out / "trajectory.h5").is_file() and (out / "checkpoint.h5").is_file()
    assert "U_sed/U0" in proc.stdout and "sphere42:8" in proc.stdout
    got, _ = frames(out)
    # frames every 0.4 t_s of dt 0.2 t_s, from 0 to 2.4 t_s
    np.testing.assert_array_equal(got["step"], np.arange(0, 13, 2))


def test_api_run_equals_the_command_line_bit_for_bit(example_run, tmp_path):
    cwd, _ = example_run
    api, options = frames(cwd / "out" / "api")
    args = ["run", *options.split(), "-rmb_t_end", "2.4", "-rmb_frame_every", "2", "-rmb_quiet"]
    run_pyrmb(args + ["-rmb_output", str(tmp_path / "cli")], check=True, timeout=300)
    cli, _ = frames(tmp_path / "cli")
    for k in FIELDS:
        assert np.array_equal(api[k], cli[k]), k


def test_cadence_in_t_s_is_a_time():
    """A cadence of 0.3 t_s with dt 0.2 t_s: the observer sees t = 0, 0.3, 0.6 t_s exactly."""
    import pyrmb
    from pyrmb.dynamics.observers import Observer

    class Times(Observer):
        needs_velocities = True

        def __init__(self):
            self.times, self.speeds = [], []

        def on_step(self, sim, state):
            self.times.append(state.t)
            self.speeds.append(np.abs(state.U[:, 2]).max())

    system = pyrmb.System.free({"sphere42": 2}, phi=0.05, seed=1)
    sim = pyrmb.Simulation(system, dt=0.2)
    seen = Times()
    sim.observe(seen, every=0.3)
    with pytest.raises(ValueError, match="every"):
        sim.observe(seen, every=0.0)
    sim.run(t_end=0.6)
    np.testing.assert_allclose(np.array(seen.times) / system.t_s, [0.0, 0.3, 0.6], rtol=1e-12, atol=1e-12)
    assert min(seen.speeds) > 0  # the velocities of each state were handed over
    assert sim.time == pytest.approx(0.6, rel=1e-12)
    with pytest.raises(ValueError, match="dt"):
        pyrmb.Simulation(system, dt=0.0)
    system.destroy()
