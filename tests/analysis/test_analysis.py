"""Analysis on synthetic data with known answers.

Analysis on synthetic data with known answers (pyrmb.analysis;
docs/numerics.md#analysis-definitions).
"""

import math
import time

import numpy as np
import pytest

from pyrmb.errors import UserError
from pyrmb.analysis import observables as obs
from pyrmb.analysis.case_analysis import analyze_ensemble
from pyrmb.analysis.ensemble import group_by_case, load_ensemble
from pyrmb.analysis.synthetic import lattice_positions, write_synthetic_run


def _within(est, se, true, k=4.0):
    assert np.isfinite(se) and se > 0
    assert abs(est - true) < k * se, (est, se, true)


# ----------------------------------------------------------------------------------------------
# pair statistics


def test_ideal_gas_rdf_is_one():
    rng = np.random.default_rng(1)
    M, F, L = 64, 300, 10.0
    q = rng.uniform(0, L, (F, M, 3))
    res = obs.pair_distribution(q, L, dr=0.25)
    g, c = res["g"][0], res["counts"][0]
    ok = c > 20
    err = g[ok] / np.sqrt(c[ok])  # Poisson error of the counts
    chi2 = np.mean(((g[ok] - 1.0) / err) ** 2)
    assert ok.sum() >= 15 and 0.5 < chi2 < 1.7, chi2
    assert abs(np.average(g[ok], weights=c[ok]) - 1.0) < 0.01  # N(N-1) normalisation: no bias
    # cylindrical g(z, r) of an ideal gas is 1 too
    gz = res["gzr"]
    assert abs(gz.mean() - 1.0) < 0.03 and abs(np.median(gz) - 1.0) < 0.1


def test_simple_cubic_lattice_peaks_and_coordination():
    n, a = 5, 2.0
    L = n * a
    q = lattice_positions(n, a)[None] + 0.3  # shifted: wrapping must not matter
    q = np.mod(q, L)
    res = obs.pair_distribution(q, L, dr=0.07)
    e, g = res["r_edges"], res["g"][0]
    V = L**3
    for dist, z in ((a, 6), (math.sqrt(2) * a, 12), (math.sqrt(3) * a, 8)):
        assert obs.coordination_number(e, g, n**3, V, dist - 0.1, dist + 0.1) == pytest.approx(z, rel=1e-12)
        k = int(dist / 0.07)
        assert g[k] > 3 and g[k] == g[max(0, k - 2) : k + 3].max()
    mid = 0.5 * (e[1:] + e[:-1])
    gap = (mid > a + 0.1) & (mid < math.sqrt(2) * a - 0.1)
    assert np.all(g[gap] == 0) and np.all(g[mid < a - 0.1] == 0)


def test_rdf_needs_a_box():
    with pytest.raises(UserError, match="periodic box"):
        obs.pair_distribution(np.zeros((1, 3, 3)), 0.0)


# ----------------------------------------------------------------------------------------------
# velocity statistics


def test_gaussian_velocities_give_back_their_statistics(tmp_path):
    U0, mean, sd_par, sd_perp = 2.0, 2.0, 1.2, 0.5
    write_synthetic_run(
        tmp_path / "r", M=64, T=3000, U0=U0, mean=mean, sd_par=sd_par, sd_perp=sd_perp, dt=0.05, seed=3
    )
    r = analyze_ensemble(load_ensemble([tmp_path / "r"]), transient=0.0, pair=False)
    s, e = r.stats, r.stats_se
    assert r.t_end == pytest.approx(2999 * 0.05 * U0)  # t / t_s = t U0 / R
    _within(s["U_sed"][0], e["U_sed"][0], mean / U0)
    _within(s["sigma_par"][0], e["sigma_par"][0], sd_par / mean)
    _within(s["sigma_perp"][0], e["sigma_perp"][0], math.sqrt(2) * sd_perp / mean)
    _within(s["Gamma"][0], e["Gamma"][0], sd_par / (math.sqrt(2) * sd_perp))
    _within(s["N_Uz"][0], e["N_Uz"][0], obs.upward_fraction_gaussian(mean, sd_par))
    assert obs.upward_fraction_gaussian(mean, sd_par) == pytest.approx(4.779, abs=1e-3)
    # the PDF of U_z/U_sed is the normal density N(1, sd_par/mean)
    x = 0.5 * (r.pdf_edges[1:] + r.pdf_edges[:-1])
    s_rel = sd_par / mean
    exact = np.exp(-0.5 * ((x - 1) / s_rel) ** 2) / (s_rel * math.sqrt(2 * math.pi))
    assert np.max(np.abs(r.pdf[0] - exact)) < 0.03 * exact.max()
    assert np.sum(r.pdf[0]) * (x[1] - x[0]) == pytest.approx(1.0, abs=1e-3)


def test_species_statistics_and_ratio(tmp_path):
    sp = np.repeat([0, 1], 16)
    for s in range(3):
        write_synthetic_run(
            tmp_path / f"r{s}",
            M=32,
            T=400,
            species=sp,
            mean=[1.2, 1.0],
            sd_par=[0.2, 0.4],
            sd_perp=[0.1, 0.3],
            seed=s,
        )
    r = analyze_ensemble(load_ensemble([tmp_path]), transient=0.0, pair=False)
    assert r.groups == ("all", "sphere42", "cube125") and r.n_runs == 3
    _within(r.stats["U_sed"][1], r.stats_se["U_sed"][1], 1.2)
    _within(r.stats["U_sed"][2], r.stats_se["U_sed"][2], 1.0)
    _within(r.stats["U_sed"][0], r.stats_se["U_sed"][0], 1.1)
    _within(r.stats["sigma_par"][2], r.stats_se["sigma_par"][2], 0.4)
    _within(r.stats["sigma_perp"][1], r.stats_se["sigma_perp"][1], math.sqrt(2) * 0.1 / 1.2)
    (a, b), m, se = r.ratio
    assert (a, b) == ("sphere42", "cube125")
    _within(m, se, 1.2)


def test_species_statistics_when_every_run_orders_its_species_differently(tmp_path):
    """Each seed's Monte Carlo start orders the species differently: masks are per run."""
    rng = np.random.default_rng(5)
    for s in range(3):
        write_synthetic_run(
            tmp_path / f"r{s}",
            M=32,
            T=400,
            species=rng.permutation(np.repeat([0, 1], 16)),
            mean=[1.2, 0.8],
            sd_par=[0.1, 0.1],
            sd_perp=[0.1, 0.1],
            seed=s,
        )
    r = analyze_ensemble(load_ensemble([tmp_path]), transient=0.0, pair=False)
    # 16 bodies x 400 frames per species and run with spreads of 0.1: the means are known to
    # about 1e-3; one run's mask on the others' bodies would give about 1.07 and 0.93
    assert r.stats["U_sed"][1] == pytest.approx(1.2, abs=0.02)
    assert r.stats["U_sed"][2] == pytest.approx(0.8, abs=0.02)
    assert r.ratio[1] == pytest.approx(1.5, abs=0.05)


def test_ensemble_standard_error_shrinks_as_inverse_sqrt_runs():
    rng = np.random.default_rng(7)
    sd = 0.3
    for R in (4, 16, 64):
        ses = [obs.ensemble_mean(rng.normal(1.0, sd, (R, 1)))[1][0] for _ in range(400)]
        assert np.mean(ses) * math.sqrt(R) == pytest.approx(sd, rel=0.12)
    m, se = obs.ensemble_mean(np.ones((1, 2)), single_run_error=[0.1, 0.2])
    np.testing.assert_array_equal(se, [0.1, 0.2])


def test_ensemble_standard_error_from_runs(tmp_path):
    # per-run U_sed differs by a run offset, so the error across runs is what matters
    rng = np.random.default_rng(0)
    for s in range(16):
        write_synthetic_run(
            tmp_path / f"r{s:02d}", M=8, T=40, seed=s, mean=1.0 + 0.05 * rng.standard_normal()
        )
    ens16 = load_ensemble([tmp_path])
    ens4 = load_ensemble(sorted(tmp_path.iterdir())[:4])
    se16 = analyze_ensemble(ens16, transient=0.0, pair=False).stats_se["U_sed"][0]
    se4 = analyze_ensemble(ens4, transient=0.0, pair=False).stats_se["U_sed"][0]
    assert 1.0 < se4 / se16 < 4.5  # expected 2 (the SE estimate of 4 runs is noisy)


def test_transient_detection(tmp_path):
    write_synthetic_run(
        tmp_path / "r",
        M=64,
        T=2000,
        mean=1.0,
        sd_par=0.2,
        dt=0.05,
        transient_amp=0.5,
        transient_tau=5.0,
        seed=5,
    )
    r = analyze_ensemble(load_ensemble([tmp_path / "r"]), pair=False)
    # bias 0.5 exp(-t/5) falls below the batch noise ~ 0.2/sqrt(64*10) near t ~ 25-35
    assert r.t0_source == "detected" and 10.0 < r.t0 < 60.0, r.t0
    _within(r.stats["U_sed"][0], r.stats_se["U_sed"][0], 1.0, k=5)
    # MSER on pure noise keeps most of the run
    t = np.arange(1000.0)
    assert obs.detect_transient(t, np.random.default_rng(0).normal(size=1000)) < 500


def test_transient_longer_than_run(tmp_path):
    write_synthetic_run(tmp_path / "r", M=8, T=20, dt=0.1)
    ens = load_ensemble([tmp_path / "r"])
    with pytest.raises(UserError, match="not shorter than the run"):
        analyze_ensemble(ens, transient=5.0)
    with pytest.raises(UserError, match="must be >= 0"):
        analyze_ensemble(ens, transient=-1.0)


def test_runs_of_different_length_use_the_shortest_grid(tmp_path):
    write_synthetic_run(tmp_path / "a", M=8, T=50, seed=1)
    write_synthetic_run(tmp_path / "b", M=8, T=80, seed=2)
    r = analyze_ensemble(load_ensemble([tmp_path]), transient=0.0, pair=False)
    assert r.t.shape == (50,) and r.used_t.shape == (50, 1) and np.all(np.isfinite(r.used_t_se))


# ----------------------------------------------------------------------------------------------
# ensembles


def test_mixed_case_ensemble_is_an_error(tmp_path):
    write_synthetic_run(tmp_path / "a", M=8, T=10, L=10.0)
    write_synthetic_run(tmp_path / "b", M=8, T=10, L=12.0)
    with pytest.raises(UserError, match="attribute 'case'"):
        load_ensemble([tmp_path / "a", tmp_path / "b"])
    write_synthetic_run(tmp_path / "c", M=8, T=10, L=11.0, case="same", phi=0.1)
    write_synthetic_run(tmp_path / "d", M=8, T=10, L=13.0, case="same", phi=0.1)
    with pytest.raises(UserError, match="attribute 'L'"):
        load_ensemble([tmp_path / "c", tmp_path / "d"])
    ens = group_by_case([tmp_path / "a", tmp_path / "b"])  # a sweep is fine
    assert [e.L for e in ens] == [12.0, 10.0]  # sorted by phi


# ----------------------------------------------------------------------------------------------
# hindered settling laws


def test_richardson_zaki_fit_recovers_n():
    phi = np.array([0.01, 0.05, 0.1, 0.2, 0.3, 0.4])
    n, se = obs.fit_richardson_zaki(phi, (1 - phi) ** 5.9)
    assert n == pytest.approx(5.9, rel=1e-12) and se < 1e-10
    rng = np.random.default_rng(2)
    U = (1 - phi) ** 6.2
    err = 0.01 * U
    fits = [
        obs.fit_richardson_zaki(phi, U * (1 + 0.01 * rng.standard_normal(phi.size)), err) for _ in range(300)
    ]
    ns = np.array([f[0] for f in fits])
    assert ns.mean() == pytest.approx(6.2, abs=0.02)
    assert np.mean([f[1] for f in fits]) == pytest.approx(ns.std(), rel=0.25)
    n1, se1 = obs.fit_richardson_zaki([0.1], [0.9**5])
    assert n1 == pytest.approx(5.0) and math.isnan(se1)


def test_settling_laws():
    assert obs.batchelor(0.1) == pytest.approx(0.345)
    assert obs.hayakawa_ichiki(0.0) == 1.0
    p = 0.2
    assert obs.hayakawa_ichiki(p) == pytest.approx(0.512 / (1.4 + 1.492 * 0.2 * 0.512))
    assert obs.sqrt_phi_guide([0.01, 0.04, 0.2], [0.1, 0.2, 0.9]) == pytest.approx(1.0)


@pytest.mark.slow
def test_analyze_125_bodies_1e5_frames_under_a_minute(tmp_path):
    L = (125 * 4 * math.pi / 3 / 0.1) ** (1 / 3)
    path = write_synthetic_run(
        tmp_path / "r", M=125, T=100_000, L=L, transient_amp=0.5, transient_tau=50.0, block=5000
    )  # 1.3 GB
    try:
        t = time.perf_counter()
        r = analyze_ensemble(load_ensemble([tmp_path / "r"]))
        elapsed = time.perf_counter() - t
    finally:
        path.unlink()
    print(f"analyze: {elapsed:.1f} s")
    assert elapsed < 60.0, elapsed
    _within(r.stats["sigma_par"][0], r.stats_se["sigma_par"][0], 0.3)
    _within(r.stats["N_Uz"][0], r.stats_se["N_Uz"][0], obs.upward_fraction_gaussian(1.0, 0.3))
