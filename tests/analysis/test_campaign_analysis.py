"""``analyze`` and ``plot`` over a campaign folder.

``analyze`` and ``plot`` over a campaign folder: synthetic runs in the folders of a real
campaign.json, with U_sed/U0 = (1 - phi)^n known per case.
"""

import csv
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from pyrmb.analysis.cli import main_analyze, main_plot
from pyrmb.analysis.synthetic import write_synthetic_run
from pyrmb.cli.campaign.plan import build_plan, parse_command_line
from pyrmb.cli.campaign.state import open_campaign, save_state

V = 4 * math.pi / 3
M, T, SEEDS = 27, 100, 4
PHI = (0.05, 0.1, 0.2, 0.3)
#: Richardson-Zaki exponents of the two monodisperse cases (same composition, told apart only
#: by their campaign case) and the relative spread of the settling speed per body and frame.
N_TRUE = {"spheres": 5.0, "spheres_soft": 3.0}
SD_REL = 0.3
MIX_PHI = (0.1, 0.2)
MIX_RATIO = 1.1  # U_sphere / U_cube of the mixture
PENDING = "spheres/phi0.3_seed4"


def _campaign(d, tmp):
    files = []
    for name in N_TRUE:
        files.append(tmp / f"{name}.opts")
        files[-1].write_text(f"-rmb_shapes sphere42:{M}\n-rmb_t_end 10\n")
    argv = [str(f) for f in files] + [
        "-rmb_campaign_phi",
        ",".join(map(str, PHI)),
        "-rmb_campaign_seeds",
        f"1:{SEEDS}",
        "-rmb_output",
        str(d),
    ]
    inv = parse_command_line(argv)
    st = open_campaign(d, build_plan(inv), inv.settings, argv)
    mix = tmp / "mix.opts"
    mix.write_text("-rmb_shapes sphere42:14,cube125:13\n-rmb_t_end 10\n")
    argv = [
        str(mix),
        "-rmb_campaign_phi",
        ",".join(map(str, MIX_PHI)),
        "-rmb_campaign_seeds",
        "1:2",
        "-rmb_output",
        str(tmp / "unused"),
    ]
    inv = parse_command_line(argv)
    st["runs"] += open_campaign(tmp / "unused", build_plan(inv), inv.settings, argv)["runs"]
    return st


@pytest.fixture(scope="module")
def camp(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("camp")
    d = tmp / "c"
    st = _campaign(d, tmp)
    for k, r in enumerate(st["runs"]):
        phi = r["phi"]
        folder = d / r["folder"]
        if r["case"] == "mix":
            u = (1 - phi) ** 4.0
            species = np.repeat([0, 1], [14, 13])
            write_synthetic_run(
                folder,
                M=M,
                T=T,
                L=(M * V / phi) ** (1 / 3),
                seed=100 + k,
                species=species,
                mean=[MIX_RATIO * u, u],
                sd_par=SD_REL * u,
                sd_perp=0.5 * SD_REL * u,
            )
        else:
            u = (1 - phi) ** N_TRUE[r["case"]] * (10.0 if r["id"] == PENDING else 1.0)
            write_synthetic_run(
                folder,
                M=M,
                T=T,
                L=(M * V / phi) ** (1 / 3),
                seed=k,
                mean=u,
                sd_par=SD_REL * u,
                sd_perp=0.5 * SD_REL * u,
            )
        r["status"] = "pending" if r["id"] == PENDING else "done"
    save_state(d, st)
    return d, st


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def per_run_used(folder):
    """U_sed/U0 of one run straight from its file: -<u_z>/U0 over all frames and bodies."""
    with h5py.File(Path(folder) / "trajectory.h5", "r") as f:
        return -float(f["frames"]["u"][:, :, 2].mean()) / float(f.attrs["U0"])


@pytest.fixture(scope="module")
def analysed(camp, tmp_path_factory):
    d, _ = camp
    assert main_analyze([str(d), "--transient", "0", "--no-pair"]) == 0
    return d / "analysis"


def test_richardson_zaki_recovers_n_per_case(analysed):
    rows = {(r["family"], r["group"]): r for r in read_csv(analysed / "richardson_zaki.csv")}
    # the analytic error of n: U_sed of (phi, seed) has the relative error SD_REL / sqrt(M T),
    # so log U averaged over the seeds has SD_REL / sqrt(M T S), and n = sum(x log U)/sum(x^2)
    # with x = log(1 - phi) has the error sigma_log / sqrt(sum x^2)
    x = np.log1p(-np.array(PHI))
    sigma_n = SD_REL / math.sqrt(M * T * SEEDS) / math.sqrt(np.sum(x * x))
    for case, n_true in N_TRUE.items():
        r = rows[(f"sphere42:{M} ({case})", "all")]
        n, se = float(r["n_RZ"]), float(r["n_RZ_stderr"])
        assert int(r["n_phi"]) == len(PHI)
        assert abs(n - n_true) < 4 * se, (case, n, se)
        assert 0.5 < se / sigma_n < 2.5, (case, se, sigma_n)


def test_error_bars_are_over_seeds_and_pending_runs_left_out(camp, analysed):
    d, st = camp
    sweep = {(r["family"], r["group"], float(r["phi"])): r for r in read_csv(analysed / "sweep.csv")}
    for case in N_TRUE:
        for phi in PHI:
            runs = [r for r in st["runs"] if r["case"] == case and r["phi"] == phi and r["status"] == "done"]
            u = np.array([per_run_used(d / r["folder"]) for r in runs])
            row = sweep[(f"sphere42:{M} ({case})", "all", phi)]
            assert (
                int(row["n_runs"]) == len(runs) == (SEEDS - 1 if (case, phi) == ("spheres", 0.3) else SEEDS)
            )
            assert float(row["U_sed"]) == pytest.approx(u.mean(), rel=1e-7)  # CSV: 8 digits
            assert float(row["U_sed_stderr"]) == pytest.approx(u.std(ddof=1) / math.sqrt(u.size), rel=1e-6)


def test_include_unfinished_adds_the_pending_run(camp, tmp_path, capsys):
    d, _ = camp
    out = tmp_path / "all"
    assert (
        main_analyze([str(d), "-o", str(out), "--transient", "0", "--no-pair", "--include-unfinished"]) == 0
    )
    assert "analysing 36 runs" in capsys.readouterr().out
    row = [
        r
        for r in read_csv(out / "sweep.csv")
        if r["family"] == f"sphere42:{M} (spheres)" and r["group"] == "all" and float(r["phi"]) == 0.3
    ]
    assert int(row[0]["n_runs"]) == SEEDS


def test_summary_line_names_the_statuses(camp, tmp_path, capsys):
    d, _ = camp
    assert main_analyze([str(d), "-o", str(tmp_path / "x"), "--transient", "0", "--no-pair"]) == 0
    out = capsys.readouterr().out
    assert (
        "36 runs (1 pending, 0 running, 35 done, 0 failed); analysing 35 runs in 10 (case, phi) ensembles"
        in out
    )
    assert "1 unfinished run(s) left out (--include-unfinished adds those with a trajectory)" in out
    assert f"Richardson-Zaki fit sphere42:{M} (spheres) [all]: n = " in out


def test_plot_campaign_every_figure_over_phi_and_mixture(camp, capsys):
    d, st = camp
    assert main_plot([str(d), "--transient", "0", "--rdf-frames", "20"]) == 0
    fig = d / "figures"
    for stem in (
        "usedt",
        "usedphi",
        "sigma",
        "pdf",
        "rdf",
        "gzr",
        "bidisperse_used",
        "bidisperse_sigma",
        "bidisperse_pdf",
        "bidisperse_rdf",
    ):
        assert (fig / f"{stem}.png").stat().st_size > 0 and (fig / f"{stem}.csv").is_file(), stem
    used = read_csv(fig / "usedphi.csv")
    fams = {r["family"] for r in used}
    assert {f"sphere42:{M} (spheres)", f"sphere42:{M} (spheres_soft)", "sphere42:14+cube125:13 (mix)"} <= fams
    # the mixture: the ratio U_sphere / U_cube per phi with its error over the two seeds
    ratio = [
        r for r in read_csv(fig / "bidisperse_used.csv") if r["quantity"].startswith("U_sphere42/U_cube125")
    ]
    assert [float(r["phi"]) for r in ratio] == list(MIX_PHI)
    for r in ratio:
        assert abs(float(r["value"]) - MIX_RATIO) < 4 * float(r["stderr"]) + 1e-3
