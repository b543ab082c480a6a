"""End to end: ``analyze`` and ``plot`` on a small synthetic ensemble, and their error paths."""

import csv
import math

import h5py
import numpy as np
import pytest

from pyrmb.analysis.cli import main_analyze, main_plot
from pyrmb.analysis.plots import FIGURES
from pyrmb.analysis.synthetic import write_synthetic_run

V = 4 * math.pi / 3


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Spheres at two phi (2 seeds each) and a 4+4 sphere/cube mixture at two phi."""
    d = tmp_path_factory.mktemp("sweep")
    for phi in (0.05, 0.2):
        L = (8 * V / phi) ** (1 / 3)
        u = (1 - phi) ** 5.9
        for s in range(2):
            write_synthetic_run(
                d / f"spheres_{phi}" / f"seed{s}",
                M=8,
                T=80,
                L=L,
                seed=s,
                mean=u,
                sd_par=0.3 * u,
                sd_perp=0.15 * u,
                transient_amp=0.3,
                transient_tau=1.0,
            )
            write_synthetic_run(
                d / f"mix_{phi}" / f"seed{s}",
                M=8,
                T=80,
                L=L,
                seed=10 + s,
                species=np.repeat([0, 1], 4),
                mean=[1.1 * u, u],
                sd_par=0.3 * u,
            )
    L = (27 * V / 0.05) ** (1 / 3)  # domain-size study: M = 27 at phi = 0.05
    write_synthetic_run(d / "spheres_M27", M=27, T=60, L=L, seed=5, mean=0.95**5.9)
    for name, sep, u in (("vertical", [0, 0, 3.0], 1.43), ("horizontal", [3.0, 0, 0], 1.27)):
        write_synthetic_run(
            d / f"pair_{name}",
            M=2,
            T=30,
            L=0.0,
            phi=0.0,
            mean=u,
            sd_par=0.001,
            sd_perp=0.001,
            positions=[[0, 0, 0], sep],
            case=f"pair {name}",
        )
    return d


def test_analyze_prints_table_and_writes_csv(sweep, tmp_path, capsys):
    out = tmp_path / "ana"
    assert main_analyze([str(sweep), "-o", str(out), "--bins", "20"]) == 0
    text = capsys.readouterr().out
    assert "U_sed/U0" in text and "sigma_par" in text and "N_Uz" in text
    assert "Richardson-Zaki fit sphere42:8 [all]" in text and "U_sphere42/U_cube125" in text
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 + 2 + 2 * 4  # 3 sphere cases, 2 pairs (all) + 2 mixtures (all, 2 species, ratio)
    assert {r["group"] for r in rows} >= {"all", "sphere42", "cube125"}
    assert (out / "sweep.csv").exists()
    for kind in ("used_t", "pdf", "rdf", "gzr"):
        assert len(list(out.glob(f"*_{kind}.csv"))) == (5 if kind in ("rdf", "gzr") else 7)


def test_plot_writes_every_figure(sweep, tmp_path, capsys):
    out = tmp_path / "fig"
    assert main_plot([str(sweep), "-o", str(out), "--rdf-frames", "20"]) == 0
    stems = [s for s in FIGURES if s != "bidisperse"] + [
        "bidisperse_used",
        "bidisperse_sigma",
        "bidisperse_pdf",
        "bidisperse_rdf",
    ]
    for s in stems:
        for ext in ("png", "pdf", "csv"):
            p = out / f"{s}.{ext}"
            assert p.exists() and p.stat().st_size > 100, p
        with open(out / f"{s}.csv") as fh:
            assert len(list(csv.reader(fh))) > 2
    assert "skipped" not in capsys.readouterr().out
    with open(out / "pairs.csv") as fh:
        rows = {r["orientation"]: r for r in csv.DictReader(fh)}
    assert float(rows["vertical"]["r/R"]) == 3.0 and float(rows["vertical"]["U_sed/U0"]) == pytest.approx(
        1.43, abs=1e-3
    )
    assert float(rows["horizontal"]["U_sed/U0"]) == pytest.approx(1.27, abs=1e-3)
    with open(out / "domainsize.csv") as fh:
        assert [int(r["M"]) for r in csv.DictReader(fh)] == [8, 27]


def test_plot_one_figure_and_unknown_name(sweep, tmp_path, capsys):
    assert main_plot([str(sweep / "spheres_0.05"), "-o", str(tmp_path), "--figure", "usedt"]) == 0
    assert (tmp_path / "usedt.png").exists() and not (tmp_path / "rdf.png").exists()
    assert main_plot([str(sweep), "-o", str(tmp_path), "--figure", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown figure nope" in err


def test_bidisperse_not_applicable(sweep, tmp_path, capsys):
    # with "all" it is skipped, asked for explicitly it is an error
    assert main_plot([str(sweep / "spheres_0.2"), "-o", str(tmp_path), "--no-pair"]) == 0
    out = capsys.readouterr().out
    assert "bidisperse  skipped" in out and "rdf         skipped" in out
    assert main_plot([str(sweep / "spheres_0.2"), "-o", str(tmp_path), "--figure", "bidisperse"]) == 2
    assert "no mixture" in capsys.readouterr().err


def test_cli_error_messages(sweep, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    with h5py.File(bad / "trajectory.h5", "w") as f:
        f.attrs["format"] = "not-pyrmb"
    assert main_analyze([str(bad), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is not a pyrmb trajectory" in err
    assert main_analyze([str(sweep / "spheres_0.05"), "--transient", "1e6", "-o", str(tmp_path / "o")]) == 2
    assert "not shorter than the run" in capsys.readouterr().err
    assert main_analyze([str(tmp_path / "nothing-here")]) == 2
    assert "no such run folder" in capsys.readouterr().err
    # two cases mixed by hand into one run folder tree is fine (a sweep); mixing inside one case is not
    write_synthetic_run(tmp_path / "x" / "a", M=8, T=20, L=10.0, case="c1", phi=0.1)
    write_synthetic_run(tmp_path / "x" / "b", M=8, T=20, L=11.0, case="c1", phi=0.1)
    assert main_analyze([str(tmp_path / "x"), "-o", str(tmp_path / "o")]) == 2
    assert "attribute 'L'" in capsys.readouterr().err


def test_free_space_run_has_no_rdf(tmp_path, capsys):
    write_synthetic_run(tmp_path / "free", M=2, T=30, L=0.0, phi=0.0)
    assert main_analyze([str(tmp_path / "free"), "-o", str(tmp_path / "o")]) == 0
    assert not list((tmp_path / "o").glob("*_rdf.csv"))


def test_main_job_on_a_real_short_run(tmp_path):
    """The main job (periodic run + analyze + plot) end to end on a few steps of runs/demo.opts."""
    from conftest import run_pyrmb

    out = tmp_path / "demo"
    proc = run_pyrmb(["main", "-rmb_steps", "6", "-rmb_output", str(out), "-rmb_quiet"], check=True)
    assert "wrote" in proc.stdout
    for name in ("trajectory.h5", "trajectory.xdmf", "checkpoint.h5"):
        assert (out / name).exists()
    ana = out / "analysis"
    for fig in ("overview", "usedt", "usedphi", "sigma", "pdf", "rdf", "gzr", "snapshot_demo_6"):
        for ext in ("png", "pdf", "csv"):
            assert (ana / f"{fig}.{ext}").stat().st_size > 0, f"{fig}.{ext}"
    assert (ana / "summary.csv").exists()
