"""The paper's curves and figures: ``analyze --curve FILE`` and ``plot --paper``.

Synthetic runs in the folders of real campaign.json files (docs/campaigns.md#the-papers-curves-and-figures):
spheres and cubes in one campaign folder, the mixture in a second, with every statistic known
per phi (U_sed/U0 = (1 - phi)^n, sigma_par, sigma_perp, N_Uz from Gaussian velocities, the g(r)
peak from fixed body-centred cubic positions).
"""

import csv
import math
import re
import shutil

import numpy as np
import pytest

from pyrmb.analysis import plots
from pyrmb.analysis.cli import main_analyze, main_plot
from pyrmb.analysis.curve import CURVE_COLUMNS
from pyrmb.analysis.case_analysis import analyze_folders
from pyrmb.analysis.synthetic import toy_shape, write_synthetic_run
from pyrmb.cli.campaign.plan import build_plan, parse_command_line
from pyrmb.cli.campaign.state import open_campaign, save_state

V = 4 * math.pi / 3
#: Bodies per run: a body-centred cubic lattice of 2 x 2 x 2 cells (16 sites).
M = 16
T, DT, SEEDS = 80, 0.1, 4
PHI = (0.02, 0.1, 0.3)
#: Richardson-Zaki exponent of each monodisperse case; its body model.
CASES = {"spheres": (5.9, "sphere42"), "cubes": (6.2, "cube125")}
#: sd_par / mean and sd_perp / mean of the synthetic velocities: sigma_par = SD_PAR,
#: sigma_perp = sqrt(2) SD_PERP, N_Uz = 100 Phi(-1 / SD_PAR).
SD_PAR, SD_PERP = 0.5, 0.25
MIX_PHI, MIX_SEEDS, MIX_RATIO, MIX_N = (0.1,), 2, 1.1, 4.0
DR = 0.05  # the g(r) bin width of analyze (its default)


def bcc_positions(L):
    """The 16 sites of a bcc lattice of 2 x 2 x 2 cells filling a box of side L (cell a = L/2)."""
    a = 0.5 * L
    g = np.array([[i, j, k] for i in range(2) for j in range(2) for k in range(2)], float) * a
    return np.concatenate([g, g + 0.5 * a])


def nearest_bcc(phi):
    """Distance sqrt(3)/2 a of the nearest bcc neighbours at phi; the only one below L/2."""
    L = (M * V / phi) ** (1 / 3)
    return 0.5 * math.sqrt(3.0) * 0.5 * L


def _open(d, tmp, name, text, phi, seeds):
    f = tmp / f"{name}.opts"
    f.write_text(text)
    argv = [str(f), "-rmb_campaign_phi", ",".join(map(str, phi)), "-rmb_campaign_seeds", seeds]
    argv += ["-rmb_output", str(d)]
    inv = parse_command_line(argv)
    return open_campaign(d, build_plan(inv), inv.settings, argv)


def _mono_campaign(d, tmp, names=tuple(CASES), seeds=f"1:{SEEDS}"):
    """A campaign folder with the monodisperse cases, every run done."""
    st = None
    for name in names:
        shape = CASES[name.rstrip("0123456789")][1]
        s = _open(d, tmp, name, f"-rmb_shapes {shape}:{M}\n-rmb_t_end 10\n", PHI, seeds)
        if st is None:
            st = s
        else:
            st["runs"] += s["runs"]
    for r in st["runs"]:
        n, shape = CASES[r["case"].rstrip("0123456789")]
        u = (1 - r["phi"]) ** n
        L = (M * V / r["phi"]) ** (1 / 3)
        write_synthetic_run(
            d / r["folder"],
            M=M,
            T=T,
            dt=DT,
            L=L,
            seed=1000 * r["seed"] + round(1000 * r["phi"]) + (7 if shape == "cube125" else 0),
            mean=u,
            sd_par=SD_PAR * u,
            sd_perp=SD_PERP * u,
            shapes=[toy_shape(shape)],
            positions=bcc_positions(L),
        )
        r["status"] = "done"
    save_state(d, st)
    return st


@pytest.fixture(scope="module")
def camp(tmp_path_factory):
    """(monodisperse campaign folder, mixture campaign folder)."""
    tmp = tmp_path_factory.mktemp("curve")
    mono = tmp / "mono"
    _mono_campaign(mono, tmp)
    mix = tmp / "mix"
    st = _open(
        mix, tmp, "mix", f"-rmb_shapes sphere42:{M // 2},cube125:{M // 2}\n", MIX_PHI, f"1:{MIX_SEEDS}"
    )
    for r in st["runs"]:
        u = (1 - r["phi"]) ** MIX_N
        means = np.array([MIX_RATIO * u, u])
        write_synthetic_run(
            mix / r["folder"],
            M=M,
            T=T,
            dt=DT,
            L=(M * V / r["phi"]) ** (1 / 3),
            seed=500 + r["seed"] + round(1000 * r["phi"]),
            species=np.repeat([0, 1], M // 2),
            mean=means,
            sd_par=SD_PAR * means,
            sd_perp=SD_PERP * means,
        )
        r["status"] = "done"
    save_state(mix, st)
    return mono, mix


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def analysed(camp, tmp_path_factory):
    """Run analyze MONO MIX --curve: (analysis folder, curve file)."""
    out = tmp_path_factory.mktemp("an")
    curve = out / "nested" / "curve.csv"
    assert main_analyze([str(camp[0]), str(camp[1]), "-o", str(out / "tables"), "--curve", str(curve)]) == 0
    return out / "tables", curve


def expected_shapes():
    keys = [(shape, phi) for _, shape in CASES.values() for phi in PHI]
    keys += [(s, phi) for s in ("mixture", "mixture:sphere42", "mixture:cube125") for phi in MIX_PHI]
    return keys


def test_curve_has_the_columns_and_one_row_per_shape_and_phi(analysed):
    _, curve = analysed
    with open(curve, newline="") as fh:
        header = next(csv.reader(fh))
    assert header == (
        "shape,phi,M,seeds,t_end,transient,U_sed_U0,U_sed_err,sigma_par,sigma_par_err,sigma_perp,"
        "sigma_perp_err,Gamma,Gamma_err,N_Uz,N_Uz_err,gr_peak"
    ).split(",")
    assert tuple(header) == CURVE_COLUMNS
    keys = [(r["shape"], float(r["phi"])) for r in read_csv(curve)]
    assert len(keys) == len(set(keys))
    assert sorted(keys) == sorted(expected_shapes())


def test_curve_values_are_those_of_the_summary_table(analysed):
    tables, curve = analysed
    rows = {(r["shape"], float(r["phi"])): r for r in read_csv(curve)}
    shape_of = {name: shape for name, (_, shape) in CASES.items()}
    seen = 0
    for s in read_csv(tables / "summary.csv"):
        if s["group"].startswith("U_"):  # the mixture's ratio row
            continue
        name = s["case"].split(":")[0]
        if name == "mix":
            shape = "mixture" if s["group"] == "all" else f"mixture:{s['group']}"
        else:
            shape = shape_of[name]
        c = rows[(shape, float(s["phi"]))]
        assert (c["M"], c["seeds"]) == (s["n_bodies"], s["n_runs"])
        assert (c["t_end"], c["transient"]) == (s["t_end/t_s"], s["t0/t_s"])
        for stat, col, err in (
            ("U_sed", "U_sed_U0", "U_sed_err"),
            ("sigma_par", "sigma_par", "sigma_par_err"),
            ("sigma_perp", "sigma_perp", "sigma_perp_err"),
            ("Gamma", "Gamma", "Gamma_err"),
            ("N_Uz", "N_Uz", "N_Uz_err"),
        ):
            assert (c[col], c[err]) == (s[stat], s[stat + "_stderr"]), (shape, stat)
        seen += 1
    assert seen == len(expected_shapes())


def test_curve_peak_is_the_largest_g_of_the_rdf_table(analysed):
    tables, curve = analysed
    summary = {(r["case"], r["group"]): r for r in read_csv(tables / "summary.csv")}
    rows = {(r["shape"], float(r["phi"])): r for r in read_csv(curve)}
    for (case, group), s in summary.items():
        if not case.startswith("mix") or group.startswith("U_"):
            continue
        tag = re.sub(r"[^A-Za-z0-9.+-]+", "_", case).strip("_")  # CaseResult.tag
        rdf = read_csv(tables / f"{tag}_rdf.csv")
        r = np.array([float(x["r/R"]) for x in rdf])
        g = np.array([float(x[f"g[{group}]"]) for x in rdf])
        shape = "mixture" if group == "all" else f"mixture:{group}"
        assert float(rows[(shape, float(s["phi"]))]["gr_peak"]) == pytest.approx(r[np.argmax(g)], abs=1e-7)


def test_curve_recovers_the_known_statistics(analysed):
    """Each value is the one the synthetic runs were built with, within 4 analytic errors."""
    _, curve = analysed
    rows = {(r["shape"], float(r["phi"])): r for r in read_csv(curve)}
    nuz = 100 * 0.5 * math.erfc(1 / (SD_PAR * math.sqrt(2)))
    for n, shape in CASES.values():
        for phi in PHI:
            r = rows[(shape, phi)]
            assert (int(r["M"]), int(r["seeds"])) == (M, SEEDS)
            assert float(r["t_end"]) == pytest.approx((T - 1) * DT)
            t0 = float(r["transient"])
            assert 0 <= t0 <= 0.5 * T * DT
            samples = M * SEEDS * (T - round(t0 / DT))  # bodies x frames after the transient
            u = (1 - phi) ** n
            err = SD_PAR * u / math.sqrt(samples)
            U, U_se = float(r["U_sed_U0"]), float(r["U_sed_err"])
            assert abs(U - u) < 4 * err, (shape, phi, U, u, err)
            assert 0.3 < U_se / err < 3, (shape, phi, U_se, err)  # an error over 4 seeds
            assert (
                abs(float(r["sigma_par"]) - SD_PAR)
                < 4 * SD_PAR / math.sqrt(2 * samples) + 4 * SD_PAR * err / u
            )
            sp = math.sqrt(2) * SD_PERP
            assert abs(float(r["sigma_perp"]) - sp) < 4 * sp / math.sqrt(4 * samples) + 4 * sp * err / u
            assert float(r["Gamma"]) == pytest.approx(SD_PAR / sp, rel=0.05)
            nuz_err = 100 * math.sqrt(nuz / 100 * (1 - nuz / 100) / samples)
            assert abs(float(r["N_Uz"]) - nuz) < 4 * nuz_err, (shape, phi, r["N_Uz"], nuz)
            # fixed bcc positions: g(r) below L/2 is one peak, at the nearest-neighbour distance
            assert abs(float(r["gr_peak"]) - nearest_bcc(phi)) <= DR / 2 + 1e-9, (shape, phi)
    for phi in MIX_PHI:
        u = (1 - phi) ** MIX_N
        for shape, mean, bodies in (
            ("mixture:sphere42", MIX_RATIO * u, M // 2),
            ("mixture:cube125", u, M // 2),
            ("mixture", 0.5 * (1 + MIX_RATIO) * u, M),
        ):
            r = rows[(shape, phi)]
            assert (int(r["M"]), int(r["seeds"])) == (M, MIX_SEEDS)
            samples = bodies * MIX_SEEDS * (T - round(float(r["transient"]) / DT))
            err = SD_PAR * MIX_RATIO * u / math.sqrt(samples)
            assert abs(float(r["U_sed_U0"]) - mean) < 4 * err, (shape, phi, r["U_sed_U0"], mean)
            if shape != "mixture":  # each species: sd_par / mean = SD_PAR
                bound = 4 * SD_PAR / math.sqrt(2 * samples) + 4 * SD_PAR * err / mean
                assert abs(float(r["sigma_par"]) - SD_PAR) < bound, (shape, phi, r["sigma_par"])


@pytest.fixture(scope="module")
def paper(camp, tmp_path_factory):
    """Run plot MONO MIX --paper: (figure folder, {stem: matplotlib figure})."""
    out = tmp_path_factory.mktemp("paper")
    figs = {}
    original = plots.save

    def keep(fig, out_dir, stem, header, rows):
        figs[stem] = fig
        return original(fig, out_dir, stem, header, rows)

    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "save", keep)
    try:
        assert main_plot([str(camp[0]), str(camp[1]), "--paper", "-o", str(out), "--rdf-frames", "4"]) == 0
    finally:
        mp.undo()
    return out, figs


PAPER_STEMS = (
    "fig04_usedt_sphere42_16_spheres",
    "fig04_usedt_cube125_16_cubes",
    "fig05_usedphi",
    "fig06_sigma",
    "fig07_pdf",
    "fig08_rdf",
    "fig09_gzr_sphere42_16_spheres",
    "fig09_gzr_cube125_16_cubes",
    "fig10_mixture_usedt_sphere42_8+cube125_8_mix",
    "fig11_mixture_usedphi",
    "fig12_mixture_sigma",
    "fig13_mixture_pdf",
    "supp2_mixture_rdf",
)


def test_plot_paper_writes_every_figure(paper):
    out, figs = paper
    for stem in PAPER_STEMS:
        for suffix in (".png", ".pdf", ".csv"):
            assert (out / f"{stem}{suffix}").stat().st_size > 0, stem + suffix
    # the two-body and domain-size figures have no runs here: skipped, and nothing else is drawn
    assert set(figs) == set(PAPER_STEMS)
    assert not list(out.glob("fig02_*")) and not list(out.glob("fig03_*"))


def test_paper_usedt_panels_are_the_phi_of_one_family(paper):
    _, figs = paper
    for stem, phis in (
        ("fig04_usedt_sphere42_16_spheres", PHI),
        ("fig10_mixture_usedt_sphere42_8+cube125_8_mix", MIX_PHI),
    ):
        titles = [ax.get_title() for ax in figs[stem].axes if ax.get_visible()]
        assert len(titles) == len(phis), (stem, titles)
        for t, phi in zip(titles, phis):
            assert f"= {phi:.3g}" in t, (stem, t)


def test_usedphi_has_the_papers_n_beside_ours(paper):
    out, figs = paper
    rows = read_csv(out / "fig05_usedphi.csv")
    assert {r["family"] for r in rows} == {f"sphere42:{M} (spheres)", f"cube125:{M} (cubes)"}
    for r in rows:
        n_paper = 5.9 if r["family"].startswith("sphere42") else 6.2
        phi = float(r["phi"])
        assert float(r["n_RZ_paper"]) == n_paper
        assert float(r["richardson_zaki_paper"]) == pytest.approx((1 - phi) ** n_paper, rel=1e-7)
        assert float(r["hayakawa_ichiki"]) == pytest.approx(
            (1 - phi) ** 3 / (1 + 2 * phi + 1.492 * phi * (1 - phi) ** 3), rel=1e-7
        )
        assert float(r["batchelor"]) == pytest.approx(1 - 6.55 * phi, rel=1e-7)
        # the runs were built with the paper's exponents: our fit finds them
        assert abs(float(r["n_RZ"]) - n_paper) < 4 * float(r["n_RZ_stderr"]) + 0.05
    labels = [t.get_text() for t in figs["fig05_usedphi"].axes[0].get_legend().get_texts()]
    assert sum("the paper's n = 5.9" in t for t in labels) == 1
    assert sum("the paper's n = 6.2" in t for t in labels) == 1
    assert sum("Richardson-Zaki, n = " in t and "$\\pm$" in t for t in labels) == 2
    assert any("Hayakawa-Ichiki" in t for t in labels) and any("Batchelor" in t for t in labels)


def test_sigma_insets_show_sigma_against_sqrt_phi_up_to_01(paper):
    out, figs = paper
    fig = figs["fig06_sigma"]
    rows = read_csv(out / "fig06_sigma.csv")
    insets = [c for ax in fig.axes for c in ax.child_axes if c.get_label() == "sqrt_phi_inset"]
    assert len(insets) == 2  # sigma_par and sigma_perp; none for Gamma
    for ins, key in zip(insets, ("sigma_par", "sigma_perp")):
        pts = {}
        for c in ins.containers:  # one errorbar per family
            x, y = c.lines[0].get_data()
            pts[c] = (np.asarray(x), np.asarray(y))
        assert len(pts) == 2
        got = sorted((round(float(a), 9), round(float(b), 6)) for x, y in pts.values() for a, b in zip(x, y))
        want = sorted(
            (round(math.sqrt(float(r["phi"])), 9), round(float(r[key]), 6))
            for r in rows
            if float(r["phi"]) <= 0.1
        )
        assert got == want and len(want) == 2 * 2
        assert "phi^{1/2}" in ins.get_xlabel()


def _copy_runs(src, dst, st_dst):
    """Copy the trajectories of src's runs into the matching run folders of dst (all done)."""
    for r in st_dst["runs"]:
        (dst / r["folder"]).mkdir(parents=True, exist_ok=True)
        shutil.copy(
            src / r["folder"].replace(r["case"], r["case"].rstrip("0123456789"), 1) / "trajectory.h5",
            dst / r["folder"],
        )
        r["status"] = "done"
    save_state(dst, st_dst)


def test_a_case_in_two_campaign_folders_is_pooled(camp, tmp_path):
    """Seeds 1-2 in one folder and 3-4 in another give the ensemble of the four."""
    mono = camp[0]
    a, b = tmp_path / "a", tmp_path / "b"
    _copy_runs(mono, a, _open(a, tmp_path, "spheres", f"-rmb_shapes sphere42:{M}\n", PHI, "1:2"))
    _copy_runs(mono, b, _open(b, tmp_path, "spheres", f"-rmb_shapes sphere42:{M}\n", PHI, "3:4"))
    whole = [r for r in analyze_folders([mono], pair=False) if r.family.endswith("(spheres)")]
    split = analyze_folders([a, b], pair=False)
    assert [(r.case, r.n_runs) for r in split] == [(r.case, SEEDS) for r in whole]
    for x, y in zip(whole, split):
        assert x.t0 == y.t0
        for k in x.stats:
            np.testing.assert_allclose(y.stats[k], x.stats[k], rtol=1e-12)
            np.testing.assert_allclose(y.stats_se[k], x.stats_se[k], rtol=1e-9)


def test_one_seed_in_two_campaign_folders_is_an_error(camp, tmp_path, capsys):
    mono = camp[0]
    a, b = tmp_path / "a", tmp_path / "b"
    _copy_runs(mono, a, _open(a, tmp_path, "spheres", f"-rmb_shapes sphere42:{M}\n", PHI, "1:2"))
    _copy_runs(mono, b, _open(b, tmp_path, "spheres", f"-rmb_shapes sphere42:{M}\n", PHI, "2:3"))
    out = tmp_path / "out"
    assert (
        main_analyze([str(a), str(b), "-o", str(out), "--no-pair", "--curve", str(tmp_path / "c.csv")]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pyrmb analyze: error: campaign case 'spheres' at phi ")
    assert "seed 2020 is both" in err[0]  # the seed attribute of run (phi 0.02, seed 2)
    assert not out.exists() and not (tmp_path / "c.csv").exists()


def test_two_cases_at_one_shape_and_phi_are_an_error(camp, tmp_path, capsys):
    """A curve holds one case per (shape, phi): two campaign cases of one composition are refused."""
    mono = camp[0]
    a = tmp_path / "a"
    st = _open(a, tmp_path, "spheres", f"-rmb_shapes sphere42:{M}\n", PHI, "1:2")
    st["runs"] += _open(tmp_path / "x", tmp_path, "spheres2", f"-rmb_shapes sphere42:{M}\n", PHI, "1:2")[
        "runs"
    ]
    _copy_runs(mono, a, st)
    curve = tmp_path / "c.csv"
    assert main_analyze([str(a), "-o", str(tmp_path / "out"), "--no-pair", "--curve", str(curve)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "pyrmb analyze: error: --curve: two cases give the point (sphere42, phi 0.02)"
    )
    assert not curve.exists() and not (tmp_path / "out").exists()


def test_curve_path_that_is_a_folder_is_refused_before_any_work(camp, tmp_path, capsys):
    out = tmp_path / "out"
    assert main_analyze([str(camp[0]), "-o", str(out), "--curve", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pyrmb analyze: error: --curve {tmp_path}: is a folder, not a file name"]
    assert not out.exists()
