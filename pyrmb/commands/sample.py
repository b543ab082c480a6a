r"""python -m pyrmb sample: static-ensemble U_sed/U0 and U_sed/U_St over phi, seeds and M.

  python -m pyrmb sample -rmb_shapes sphere42:1 -rmb_sample_phi 0.1,0.24 -rmb_sample_M 27,64,125 \
      -rmb_sample_seeds 1:10 -rmb_ewald_tol 1e-4 -rmb_sample_output out/static_spheres

writes, in the output folder, samples.csv (one row per configuration, appended as it finishes;
a re-invocation skips the rows already there), summary.csv (per phi and M: means over seeds
+- standard errors beside the theories) and extrapolation.csv (per phi: the M -> infinity fit in
M^(-1/3)).  The physics is in pyrmb.static_ensemble.
"""

import logging
import os

import numpy as np

from ..errors import UserError
from ..packing import PHI_MAX, PackingError
from ..shapes import parse_species
from .. import static_ensemble as se
from ..value_lists import parse_phi_list

_log = logging.getLogger(__name__)


def _sweep(c):
    try:
        phis = parse_phi_list(c.sample_phi, PHI_MAX)
    except ValueError as exc:
        raise UserError(f"-rmb_sample_phi {c.sample_phi}: {exc}")
    try:
        seeds = se.parse_seeds(c.sample_seeds)
    except ValueError as exc:
        raise UserError(f"-rmb_sample_seeds {c.sample_seeds}: {exc} (use a range first:last or a list a,b,c)")
    shapes, counts = parse_species(c.shapes, c.blob_radius, c.eta)
    if c.sample_M:
        try:
            Ms = se.parse_int_list(c.sample_M)
        except ValueError as exc:
            raise UserError(f"-rmb_sample_M {c.sample_M}: {exc}")
        if any(M < len(counts) for M in Ms):
            raise UserError(
                f"-rmb_sample_M {c.sample_M}: every M must be >= {len(counts)} (one body per species)"
            )
    else:
        Ms = [sum(counts)]
    return sorted(set(phis)), sorted(set(Ms)), seeds, shapes, counts


def main(app):
    """Write samples.csv, summary.csv and extrapolation.csv of the static ensemble."""
    c = app.config
    if c.mobility != "periodic":
        raise UserError(
            f"-rmb_mobility {c.mobility}: sample needs the periodic box (U0 is the isolated body in it)"
        )
    if c.force_per != "body":
        raise UserError(
            f"-rmb_force_per {c.force_per}: sample takes the force per body (a static "
            "solve has no steric forces, so the reading of the force does not change "
            "U/U0 of one species)"
        )
    phis, Ms, seeds, shapes, counts = _sweep(c)
    try:
        sampler = se.StaticSampler(app.comm, c, shapes, counts)
    except ValueError as exc:
        raise UserError(f"-rmb_force {','.join(map(str, c.force))}: {exc}")
    out = c.sample_output
    path = os.path.join(out, "samples.csv")
    mix = "+".join(f"{s.name}:{n}" for s, n in zip(shapes, counts))
    header = (
        f"pyrmb sample: shapes {mix} (scaled to M), mobility {c.mobility}, ewald_tol {c.ewald_tol:g}, "
        f"ewald_xi {c.ewald_xi:g}, mc_sweeps {c.mc_sweeps}, force {','.join(f'{v:g}' for v in c.force)}, "
        f"torque {','.join(f'{v:g}' for v in c.torque)}"
    )
    rows, problem = [], None
    if app.rank == 0:
        try:
            os.makedirs(out, exist_ok=True)
            old, rows = se.read_samples(path)
            if old is not None and old != header:
                problem = (
                    f"-rmb_sample_output {out}: samples.csv holds another case ('{old}'); "
                    f"these options give '{header}'; choose another folder (nothing was changed)"
                )
        except (OSError, ValueError) as exc:
            problem = f"-rmb_sample_output {out}: {exc}"
    problem, rows = app.comm.bcast((problem, rows))
    if problem:
        raise UserError(problem)
    done = {(r["phi"], r["M"], r["seed"]) for r in rows}
    # seed-major order: an interrupted sweep has its first seeds at every (phi, M)
    todo = [(phi, M, s) for s in seeds for phi in phis for M in Ms if (phi, M, s) not in done]
    _log.info(
        f"# pyrmb sample: {mix}, phi {phis}, M {Ms}, seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}); "
        f"{len(todo)} configurations to solve, {len(done)} already in {path}; {app.size} rank(s)"
    )
    _log.info(
        f"# {'phi':>6s} {'M':>5s} {'seed':>5s} {'L':>8s} {'U/U0':>9s} {'U/U_St':>9s} {'its':>4s} {'s':>6s}  done  ETA"
    )
    wall = 0.0
    for k, (phi, M, s) in enumerate(todo, 1):
        try:
            r = sampler.sample(phi, M, s).as_dict()
        except PackingError as exc:
            raise UserError(f"-rmb_sample_phi {exc}") from None
        if app.rank == 0:
            se.append_sample(path, r, header)
        rows.append(r)
        wall += r["seconds"]
        _log.info(
            f"  {phi:6.3f} {M:5d} {s:5d} {r['L']:8.4f} {r['U_over_U0']:9.5f} {r['U_over_USt']:9.5f} "
            f"{r['iterations']:4d} {r['seconds']:6.1f}  {k}/{len(todo)}  {wall / k * (len(todo) - k) / 60:.1f} min"
        )
    sampler.destroy()
    wanted = set(phis), set(Ms), set(seeds)
    rows = [r for r in rows if r["phi"] in wanted[0] and r["M"] in wanted[1] and r["seed"] in wanted[2]]
    kind = shapes[0].kind
    summary = se.summarise(rows, kind)
    extra = se.extrapolate(summary, kind)
    if app.rank == 0:
        se.write_table(os.path.join(out, "summary.csv"), se.SUMMARY_FIELDS, summary, header)
        se.write_table(os.path.join(out, "extrapolation.csv"), se.EXTRAPOLATION_FIELDS, extra, header)
    _print_tables(app, summary, extra, out)
    return 0


def _pm(v, e, w=8):
    return f"{v:{w}.4f} +- {e:.4f}" if np.isfinite(e) else f"{v:{w}.4f} +- {'nan':>6s}"


def _print_tables(app, summary, extra, out):
    _log.info(
        "# static ensembles (U over U0: same box; over U_St: free space; theories over U_St, "
        "'box' = minus 1.76 (phi/M)^(1/3))"
    )
    _log.info(
        f"# {'phi':>6s} {'M':>5s} {'seeds':>5s} {'U/U0':>18s} {'U/U_St':>18s} {'Batchelor':>9s} "
        f"{'H-I':>7s} {'R-Z':>7s} {'Bat.box':>8s} {'H-I box':>8s}"
    )
    for s in summary:
        _log.info(
            f"  {s['phi']:6.3f} {s['M']:5d} {s['seeds']:5d} {_pm(s['U_over_U0'], s['U_over_U0_err'])} "
            f"{_pm(s['U_over_USt'], s['U_over_USt_err'])} {s['batchelor']:9.4f} {s['hayakawa_ichiki']:7.4f} "
            f"{s['richardson_zaki']:7.4f} {s['batchelor_box']:8.4f} {s['hayakawa_ichiki_box']:8.4f}"
        )
    if extra:
        _log.info("# M -> infinity, linear in M^(-1/3)")
        _log.info(
            f"# {'phi':>6s} {'M':>12s} {'U/U0 inf':>18s} {'U/U_St inf':>18s} {'slope U_St':>18s} "
            f"{'theory':>7s} {'Batchelor':>9s} {'H-I':>7s} {'R-Z':>7s}"
        )
        for e in extra:
            _log.info(
                f"  {e['phi']:6.3f} {e['M_values']:>12s} {_pm(e['U_over_U0_inf'], e['U_over_U0_inf_err'])} "
                f"{_pm(e['U_over_USt_inf'], e['U_over_USt_inf_err'])} {_pm(e['slope_USt'], e['slope_USt_err'])} "
                f"{e['slope_theory']:7.3f} {e['batchelor']:9.4f} {e['hayakawa_ichiki']:7.4f} {e['richardson_zaki']:7.4f}"
            )
    _log.info(f"# wrote {out}/samples.csv, summary.csv, extrapolation.csv")
