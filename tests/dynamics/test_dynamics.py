"""Dynamics in free space: pair settling, steric contact, time-step convergence order."""

import os

import h5py
import numpy as np
import pytest

from conftest import run_pyrmb
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.bodies.shapes import load_shape

FREE = ["run", "-rmb_mobility", "free", "-rmb_quiet", "-rmb_plots", "0"]


def frames(folder):
    with h5py.File(os.path.join(folder, "trajectory.h5"), "r") as f:
        return {k: f["frames"][k][()] for k in ("step", "time", "q", "theta", "u", "omega")}, dict(f.attrs)


def run_config(tmp_path, text, name, *args):
    cfg = tmp_path / f"{name}.txt"
    cfg.write_text(text)
    out = tmp_path / name
    run_pyrmb(FREE + ["-rmb_config", str(cfg), "-rmb_output", str(out), *args], check=True)
    return frames(out)


def test_side_by_side_pair_settles_at_pair_velocity(tmp_path):
    # horizontal pair at r = 3R: U/U0 = 1.266802 (docs/validation.md#two-spheres: exact two-sphere
    # value; the 42-blob model is within 0.1% there); rigid spheres keep their separation
    # (reversibility), the rotating 42-blob shells only up to their discretisation: a drift of 2e-5
    # R per t_s was seen, so the bound is 1e-4 R per t_s of run
    fr, attrs = run_config(
        tmp_path,
        "sphere42 -1.5 0 0 1 0 0 0\nsphere42 1.5 0 0 1 0 0 0\n",
        "pair",
        "-rmb_dt",
        "0.5",
        "-rmb_steps",
        "8",
        "-mob_ksp_rtol",
        "1e-10",
        "-rmb_psi0",
        "0",
    )
    U0 = attrs["U0"]
    uz = -fr["u"][:, :, 2] / U0
    assert np.allclose(uz, 1.266802, rtol=1e-3)
    sep = np.linalg.norm(fr["q"][:, 1] - fr["q"][:, 0], axis=1)
    assert np.all(np.abs(sep - 3.0) <= 1e-4 * fr["time"] / attrs["t_s"] + 1e-12)
    assert np.allclose(np.linalg.norm(fr["theta"], axis=2), 1.0, atol=1e-13)


def test_head_on_approach_is_stopped_by_steric_repulsion(tmp_path):
    # the upper sphere is pushed down with an extra force 1 (14-column configuration line)
    text = "sphere42 0 0 0 1 0 0 0\nsphere42 0.05 0 2.3 1 0 0 0 0 0 -1 0 0 0\n"
    fr, _ = run_config(tmp_path, text, "headon", "-rmb_dt", "0.05", "-rmb_steps", "60")
    s = load_shape("sphere42")
    b = 0.1 * s.a  # paper table 1: b = a/10
    dmin = []
    for q, th in zip(fr["q"], fr["theta"]):
        R = rotation_matrix(th)
        A, B = q[0] + s.r_ref @ R[0].T, q[1] + s.r_ref @ R[1].T
        dmin.append(np.linalg.norm(A[:, None] - B[None], axis=-1).min())
    dmin = np.array(dmin)
    assert dmin[0] > 2 * s.a  # they start apart ...
    assert dmin.min() < 2 * s.a + 2 * b  # ... come into steric range ...
    # ... and the repulsion (force psi0/b per blob pair at contact, 0.45 >> the push) keeps every
    # blob pair of different bodies outside 2a - b
    assert dmin.min() > 2 * s.a - b


CUBES = (
    "cube125 0 0 0 0.9238795325112867 0.3826834323650898 0 0 0 0 0 0 0.3 0\n"
    "cube125 2.6 0.4 0.8 0.8660254037844386 0 0.5 0 0 0 0 0.2 0 0\n"
)


SCHEMES = {
    "euler": (["-dyn_ts_type", "euler"], 1),
    "rk2a": (["-dyn_ts_type", "rk"], 2),  # the default
    "ssp": (["-dyn_ts_type", "ssp"], 2),  # PETSc's default rks2
    "rk3bs": (["-dyn_ts_type", "rk", "-dyn_ts_rk_type", "3bs"], 3),
}


def final_state(fr):
    return np.concatenate([fr["q"][-1].ravel(), fr["theta"][-1].ravel()])


#: The default suite checks the order of the run's own integrator (rk2a) and of a third-order
#: scheme (rk3bs, also the adaptive test's); the other PETSc schemes are in ./rmb.sh slow.
SLOW_SCHEMES = ("euler", "ssp")


@pytest.mark.parametrize(
    "scheme", [pytest.param(k, marks=pytest.mark.slow) if k in SLOW_SCHEMES else k for k in sorted(SCHEMES)]
)
def test_time_step_convergence_order(tmp_path, scheme):
    # a settling, rotating cube pair (extra torques), steric off, to t = 1.6 t_s with dt, dt/2, dt/4
    args, order = SCHEMES[scheme]
    ends = []
    for dt in (0.4, 0.2, 0.1):
        fr, _ = run_config(
            tmp_path,
            CUBES,
            f"{scheme}_{dt}",
            "-rmb_dt",
            str(dt),
            "-rmb_t_end",
            "1.6",
            *args,
            "-rmb_psi0",
            "0",
            "-mob_ksp_rtol",
            "1e-12",
        )
        assert fr["step"][-1] == round(1.6 / dt)
        ends.append(final_state(fr))
    e1 = np.abs(ends[0] - ends[1]).max()
    e2 = np.abs(ends[1] - ends[2]).max()
    observed = np.log2(e1 / e2)
    assert abs(observed - order) < 0.25, observed


def test_adaptive_rk3bs_reaches_end_time_accurately(tmp_path):
    # adaptive 3bs at tolerance 1e-8 against fixed-step 3bs at dt = 0.1 t_s, whose own error
    # (from the convergence study: ~1.5e-8 R, third order) bounds the difference
    common = [
        "-rmb_t_end",
        "1.6",
        "-dyn_ts_type",
        "rk",
        "-dyn_ts_rk_type",
        "3bs",
        "-rmb_psi0",
        "0",
        "-mob_ksp_rtol",
        "1e-12",
    ]
    fixed, attrs = run_config(tmp_path, CUBES, "fixed", "-rmb_dt", "0.1", *common)
    adapt, _ = run_config(
        tmp_path,
        CUBES,
        "adapt",
        "-rmb_dt",
        "0.4",
        "-dyn_ts_adapt_type",
        "basic",
        "-dyn_ts_rtol",
        "1e-8",
        "-dyn_ts_atol",
        "1e-8",
        *common,
    )
    assert adapt["time"][-1] == pytest.approx(1.6 * attrs["t_s"], rel=1e-12)  # MATCHSTEP
    assert adapt["step"][-1] != round(1.6 / 0.4)  # it adapted
    assert np.abs(final_state(adapt) - final_state(fixed)).max() < 1e-7
