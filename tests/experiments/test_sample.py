"""python -m pyrmb sample: static ensembles of equilibrium configurations (pyrmb.experiments.static_ensemble).

References: exact identities (one body: U/U0 = 1; a line fit of exact data), Hasimoto's
periodic-box correction of one sphere, the published theory values, rank-count agreement,
resumption equal to an uninterrupted sweep, and (slow) the dilute pair-sum prediction.
"""

import csv
import math

import numpy as np
import pytest

from conftest import run_pyrmb
from pyrmb.experiments import static_ensemble as se
from pyrmb.option_text import parse_real_list, parse_seeds

FAST = ["-rmb_shapes", "sphere42:1", "-rmb_ewald_tol", "1e-8", "-mob_ksp_rtol", "1e-11"]


def read_csv(path):
    with open(path) as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    return list(csv.DictReader(lines))


# ------------------------------------------------------------------------------ pure functions
def test_extrapolation_recovers_a_known_intercept_exactly():
    M = np.array([27, 64, 125, 216])
    x = M ** (-1 / 3)
    a, b = 0.4321, -0.987
    y = a + b * x
    err = np.array([0.01, 0.02, 0.005, 0.03])
    for e in (err, None):
        fa, fb, ea, eb = se.fit_line(x, y, e)
        assert fa == pytest.approx(a, abs=1e-13) and fb == pytest.approx(b, abs=1e-13)
    # the same through extrapolate() from a summary
    summary = [
        dict(phi=0.1, M=int(m), U_over_U0=v, U_over_U0_err=e, U_over_USt=v / 2, U_over_USt_err=e / 2)
        for m, v, e in zip(M, y, err)
    ]
    (row,) = se.extrapolate(summary, "sphere")
    assert row["U_over_U0_inf"] == pytest.approx(a, abs=1e-13)
    assert row["U_over_USt_inf"] == pytest.approx(a / 2, abs=1e-13)
    assert row["slope_theory"] == pytest.approx(-1.76 * 0.1 ** (1 / 3))


def test_fit_errors_match_numpy_polyfit_covariance():
    rng = np.random.default_rng(3)
    x = np.array([1 / 3, 1 / 4, 1 / 5, 1 / 6])
    err = np.array([0.01, 0.02, 0.015, 0.01])
    y = 0.5 - 0.8 * x + err * rng.standard_normal(4)
    a, b, ea, eb = se.fit_line(x, y, err)
    (pb, pa), cov = np.polyfit(x, y, 1, w=1 / err, cov="unscaled")
    chi2 = np.sum(((y - pa - pb * x) / err) ** 2)
    scale = max(1.0, chi2 / 2)
    assert (a, b) == pytest.approx((pa, pb), rel=1e-12)
    assert ea == pytest.approx(math.sqrt(cov[1, 1] * scale), rel=1e-10)
    assert eb == pytest.approx(math.sqrt(cov[0, 0] * scale), rel=1e-10)
    (pb, pa), cov = np.polyfit(x, y, 1, cov=True)  # unweighted: errors from the scatter
    a, b, ea, eb = se.fit_line(x, y)
    assert ea == pytest.approx(math.sqrt(cov[1, 1]), rel=1e-10)
    with pytest.raises(ValueError):
        se.fit_line([0.2, 0.2], [1.0, 2.0])


def test_theory_columns_published_values():
    th = se.theory_columns(0.1, "sphere")
    assert th["batchelor"] == pytest.approx(0.345)
    assert th["richardson_zaki"] == pytest.approx(0.537, abs=5e-4)  # (1 - phi)^5.9, docs/reproduction.md
    assert th["hayakawa_ichiki"] == pytest.approx(0.729 / (1.2 + 0.1492 * 0.729))
    assert se.theory_columns(0.1, "cube")["richardson_zaki"] == pytest.approx(0.9**6.2)
    assert math.isnan(se.theory_columns(0.1, "generic")["richardson_zaki"])
    # 1.76 (phi/N)^(1/3) is Hasimoto's 2.8373 R/L for spheres of radius 1 (docs/validation.md)
    L = (125 * 4 * math.pi / 3 / 0.1) ** (1 / 3)
    assert se.finite_box_shift(0.1, 125) == pytest.approx(2.8373 / L, rel=2e-3)


def test_sweep_parsing_and_counts():
    assert parse_seeds("3:6") == [3, 4, 5, 6]
    for bad in ("6:3", "a:b", "1,,2", "-1:2", "5,1,5"):
        with pytest.raises(ValueError):
            parse_seeds(bad)
    assert parse_real_list("0.05, 0.1") == [0.05, 0.1]
    assert se.scaled_counts([75, 75], 125) == [63, 62]
    assert se.scaled_counts([1], 27) == [27]
    assert sum(se.scaled_counts([3, 2, 2], 10)) == 10


def test_low_mode_oseen_sum_against_a_pair_double_sum():
    rng = np.random.default_rng(5)
    L, q = 9.0, rng.uniform(0, 9.0, (7, 3))
    n = [
        (a, b, c)
        for a in range(-1, 2)
        for b in range(-1, 2)
        for c in range(-1, 2)
        if 0 < a * a + b * b + c * c <= 2
    ]
    ref = 0.0
    for v in n:
        k = 2 * math.pi / L * np.array(v, dtype=float)
        pair = sum(math.cos(k @ (qi - qj)) for qi in q for qj in q)  # |rho_k|^2
        ref += (1 - k[2] ** 2 / (k @ k)) / (k @ k) * pair
    ref *= 6 * math.pi / (len(q) * L**3)
    assert se.low_mode_oseen_sum(q, L, 2) == pytest.approx(ref, rel=1e-12)
    # periodic and translation invariant
    assert se.low_mode_oseen_sum((q + [1.3, -7.0, L]) % L, L, 2) == pytest.approx(ref, rel=1e-12)


def test_summary_mean_and_standard_error():
    rows = [
        dict(phi=0.1, M=27, seed=s, U0=0.04, U_St=0.05, U_over_U0=v, U_over_USt=0.8 * v)
        for s, v in enumerate([0.5, 0.6, 0.7])
    ]
    (s,) = se.summarise(rows, "sphere")
    assert s["seeds"] == 3 and s["U_over_U0"] == pytest.approx(0.6)
    assert s["U_over_U0_err"] == pytest.approx(0.1 / math.sqrt(3))
    assert s["batchelor_box"] == pytest.approx(0.345 - 1.76 * (0.1 / 27) ** (1 / 3))


# ------------------------------------------------------------------------------ the command
def test_single_body_settles_at_U0_and_hasimoto(tmp_path):
    out = tmp_path / "one"
    run_pyrmb(
        [
            "sample",
            *FAST,
            "-rmb_sample_phi",
            "0.005,0.01",
            "-rmb_sample_M",
            "1",
            "-rmb_sample_seeds",
            "1:2",
            "-rmb_sample_output",
            str(out),
        ],
        check=True,
    )
    rows = read_csv(out / "samples.csv")
    assert len(rows) == 4
    for r in rows:
        # the same body alone in the same box at another position and orientation: U/U0 = 1.
        # Translation invariance holds to the Ewald tolerance; the orientation of the 42-blob
        # sphere in the cubic box enters at high order in R/L (5e-6 at L = 5.2, below 3e-7 at
        # the L = 7.5 and 9.4 used here)
        assert abs(float(r["U_over_U0"]) - 1.0) < 1e-6
        # U0/U_St against Hasimoto's series (docs/validation.md), radius 1
        x = 1.0 / float(r["L"])
        assert float(r["U0"]) / float(r["U_St"]) == pytest.approx(
            1 - 2.8373 * x + 4.19 * x**3 - 27.4 * x**6, abs=2e-3
        )


@pytest.mark.mpi
def test_two_ranks_and_resumption_agree_with_one_uninterrupted_rank(tmp_path):
    common = [*FAST, "-rmb_sample_phi", "0.05,0.1", "-rmb_sample_M", "4,8"]
    one, two = tmp_path / "one", tmp_path / "two"
    run_pyrmb(["sample", *common, "-rmb_sample_seeds", "1:2", "-rmb_sample_output", str(one)], check=True)
    run_pyrmb(["sample", *common, "-rmb_sample_seeds", "1", "-rmb_sample_output", str(two)], n=2, check=True)
    proc = run_pyrmb(
        ["sample", *common, "-rmb_sample_seeds", "1:2", "-rmb_sample_output", str(two)], n=2, check=True
    )
    assert "4 configurations to solve, 4 already in" in proc.stdout
    key = lambda r: (float(r["phi"]), int(r["M"]), int(r["seed"]))  # noqa: E731
    r1 = {key(r): r for r in read_csv(one / "samples.csv")}
    r2 = {key(r): r for r in read_csv(two / "samples.csv")}
    assert sorted(r1) == sorted(r2) and len(r1) == 8
    for k in r1:
        assert float(r2[k]["L"]) == float(r1[k]["L"])
        for col in ("U_over_U0", "U_over_USt", "U0"):
            assert float(r2[k][col]) == pytest.approx(float(r1[k][col]), rel=1e-8)
    s1, s2 = read_csv(one / "summary.csv"), read_csv(two / "summary.csv")
    assert [r["seeds"] for r in s1] == ["2"] * 4
    for a, b in zip(s1, s2):
        assert float(b["U_over_U0"]) == pytest.approx(float(a["U_over_U0"]), rel=1e-8)
    ex = read_csv(one / "extrapolation.csv")
    assert [float(r["phi"]) for r in ex] == [0.05, 0.1]


def test_seed_is_the_t0_state_of_run(tmp_path):
    """Seed s of sample is the initial state of ``run -rmb_seed s``.

    Seed s of sample is frame 0 of `run -rmb_seed s` (steric forces off): same L, U0, U_St,
    and U_sed as the analysis computes it from the trajectory.
    """
    from pyrmb.analysis.observables import frame_moments, group_masks
    from pyrmb.io import read_trajectory

    opts = [*FAST, "-rmb_mc_sweeps", "50"]
    run_pyrmb(
        [
            "run",
            *opts,
            "-rmb_shapes",
            "sphere42:6",
            "-rmb_phi",
            "0.05",
            "-rmb_seed",
            "3",
            "-rmb_psi0",
            "0",
            "-rmb_steps",
            "1",
            "-rmb_quiet",
            "-rmb_output",
            str(tmp_path / "run"),
        ],
        check=True,
    )
    run_pyrmb(
        [
            "sample",
            *opts,
            "-rmb_sample_phi",
            "0.05",
            "-rmb_sample_M",
            "6",
            "-rmb_sample_seeds",
            "3",
            "-rmb_sample_output",
            str(tmp_path / "s"),
        ],
        check=True,
    )
    (row,) = read_csv(tmp_path / "s" / "samples.csv")
    traj = read_trajectory(str(tmp_path / "run" / "trajectory.h5"))
    groups, mask = group_masks(traj.species, traj.species_names)
    mom = frame_moments(traj, groups, mask)
    assert float(row["U0"]) == pytest.approx(float(traj.attrs["U0"]), rel=1e-9)
    assert float(row["U_St"]) == pytest.approx(float(traj.attrs["U_St"]), rel=1e-12)
    assert float(row["L"]) == pytest.approx(float(traj.attrs["L"]), rel=1e-9)
    assert float(row["U_over_U0"]) == pytest.approx(mom.used[0, 0], rel=1e-8)


@pytest.mark.parametrize(
    "args, flag",
    [
        (["-rmb_sample_phi", "0.7"], "-rmb_sample_phi 0.7"),
        (["-rmb_sample_phi", "0.1,x"], "-rmb_sample_phi 0.1,x"),
        (["-rmb_sample_seeds", "5:2"], "-rmb_sample_seeds 5:2"),
        (["-rmb_sample_M", "2,0"], "-rmb_sample_M 2,0"),
        (["-rmb_mobility", "free"], "-rmb_mobility free"),
    ],
)
def test_bad_input_one_line(tmp_path, args, flag):
    proc = run_pyrmb(["sample", *FAST, "-rmb_sample_output", str(tmp_path / "x"), *args])
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pyrmb sample: error: " + flag)


def test_other_case_in_output_folder_is_refused(tmp_path):
    out = tmp_path / "case"
    base = [
        "sample",
        *FAST,
        "-rmb_sample_phi",
        "0.01",
        "-rmb_sample_M",
        "1",
        "-rmb_sample_seeds",
        "1",
        "-rmb_sample_output",
        str(out),
    ]
    run_pyrmb(base, check=True)
    before = (out / "samples.csv").read_text()
    proc = run_pyrmb(base + ["-rmb_ewald_tol", "1e-6"])
    assert proc.returncode == 2 and "holds another case" in proc.stderr
    assert (out / "samples.csv").read_text() == before


# ------------------------------------------------------------------------------ physics (slow)
#: Sedimentation coefficient of dilute random spheres (Batchelor 1972, docs/validation.md).
BATCHELOR_COEFFICIENT = -6.55
#: Allowance on that coefficient for the 42-blob RPY model (no exact two-sphere near field:
#: Batchelor's -6.55 holds a near-field share of about -1.5).
MODEL_COEFFICIENT_ALLOWANCE = 1.5


@pytest.mark.slow
def test_dilute_static_settling_follows_the_pair_sum(tmp_path):
    """Dilute static settling follows the O(phi) pair sum.

    At phi = 0.01 and N = 8, the O(phi) pair sum in the periodic box gives
    U_N/U_St = U0/U_St + k phi (N-1)/N with k = -6.55: each of the N-1 partners takes the share
    phi/N of Batchelor's excluded-volume average, and U0 holds the finite-box shift
    1.76 (phi/N)^(1/3).  The mean over 200 seeds must match within 3 standard errors plus the
    model allowance on k, and 3 standard errors must resolve the hindrance to half of it (the
    seed-to-seed spread, about 1.35 R/L, comes from the box's lowest density modes).  A mean
    normalised by U_St instead of U0 misses by 0.2, no hindrance at all by 0.07.
    """
    phi, N = 0.01, 8
    out = tmp_path / "dilute"
    run_pyrmb(
        [
            "sample",
            "-rmb_shapes",
            "sphere42:1",
            "-rmb_ewald_tol",
            "1e-5",
            "-rmb_sample_phi",
            str(phi),
            "-rmb_sample_M",
            str(N),
            "-rmb_sample_seeds",
            "1:200",
            "-rmb_sample_output",
            str(out),
        ],
        check=True,
        timeout=3000,
    )
    rows = read_csv(out / "samples.csv")
    u = np.array([float(r["U_over_U0"]) for r in rows])
    ratio = float(rows[0]["U0"]) / float(rows[0]["U_St"])
    mean, err = u.mean(), u.std(ddof=1) / math.sqrt(u.size)
    pair = phi * (N - 1) / N / ratio
    predicted = 1.0 + BATCHELOR_COEFFICIENT * pair
    assert abs(mean - predicted) < 3 * err + MODEL_COEFFICIENT_ALLOWANCE * pair, (mean, err, predicted)
    assert 3 * err < 0.5 * abs(BATCHELOR_COEFFICIENT) * pair
