"""The statistics of static ensembles: theory columns, means over seeds, the M -> infinity fit.

The theories and the extrapolation in x = M^(-1/3) that :mod:`pyrmb.static_ensemble` describes
(values collected in docs/validation.md, 'Hindered settling'): the Batchelor, Hayakawa-Ichiki and
Richardson-Zaki columns, the finite-box shift, the per-(phi, M) means with standard errors, the
weighted straight-line fit, and the point-force settling speed of the lowest density modes.
"""

import math

import numpy as np

from .analysis.observables import batchelor, hayakawa_ichiki, richardson_zaki

__all__ = [
    "RZ_EXPONENT",
    "FINITE_BOX_COEFFICIENT",
    "finite_box_shift",
    "theory_columns",
    "low_mode_oseen_sum",
    "summarise",
    "fit_line",
    "extrapolate",
]

#: Richardson-Zaki exponents fitted by the paper (docs/validation.md): shape kind -> n.
RZ_EXPONENT = {"sphere": 5.9, "cube": 6.2}
#: Finite-box coefficient c of U_N = U_inf - c U_St (phi/N)^(1/3) (Phillips, Brady & Bossis
#: 1988; Ladd 1990; docs/validation.md).  c (phi/N)^(1/3) = 2.837 R/L for spheres: Hasimoto's
#: first-order correction of one body in a periodic box.
FINITE_BOX_COEFFICIENT = 1.76


# ------------------------------------------------------------------------------ theories
def finite_box_shift(phi, M):
    """FINITE_BOX_COEFFICIENT (phi/M)^(1/3): U_inf/U_St - U_M/U_St of the finite box."""
    return FINITE_BOX_COEFFICIENT * (np.asarray(phi, dtype=float) / np.asarray(M, dtype=float)) ** (1 / 3)


def theory_columns(phi, kind):
    """The theory columns of the static table at phi.

    Batchelor, Hayakawa-Ichiki and Richardson-Zaki (exponent of `kind`, NaN for other kinds)
    at phi, all over U_St, infinite system -> dict.
    """
    n = RZ_EXPONENT.get(kind)
    return {
        "batchelor": float(batchelor(phi)),
        "hayakawa_ichiki": float(hayakawa_ichiki(phi)),
        "richardson_zaki": float(richardson_zaki(phi, n)) if n else float("nan"),
    }


# ------------------------------------------------------------------------------ low density modes
def low_mode_oseen_sum(q, L, n2_max=3):
    """Point-force (Oseen) settling speed of the lowest density modes of a periodic box, / U_St.

    X = (6 pi R / (M L^3)) sum_{0 < |n|^2 <= n2_max} (1 - k_z^2/k^2) / k^2 |rho_k|^2,
    k = 2 pi n / L, rho_k = sum_p exp(i k . q_p); R = 1 (lengths in units of R).  It is the mean
    over bodies of the far-field velocity, under unit forces along -z, carried by those modes
    (docs/numerics.md#the-saddle-system: the k = 0 mode is dropped).  q (M, 3), L box side -> float.
    """
    q = np.asarray(q, dtype=float)
    r = int(math.isqrt(int(n2_max)))
    g = np.arange(-r, r + 1)
    n = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    n2 = (n * n).sum(axis=1)
    n = n[(n2 > 0) & (n2 <= n2_max)]
    k = (2.0 * math.pi / L) * n
    k2 = (k * k).sum(axis=1)
    rho = np.exp(1j * (q @ k.T)).sum(axis=0)
    return float(6.0 * math.pi / (len(q) * L**3) * np.sum((1.0 - k[:, 2] ** 2 / k2) / k2 * np.abs(rho) ** 2))


# ------------------------------------------------------------------------------ statistics
def _mean_err(x):
    x = np.asarray(x, dtype=float)
    err = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else float("nan")
    return float(x.mean()), err


def summarise(rows, kind):
    """Means over seeds per (phi, M), with standard errors and theory columns.

    Per-(phi, M) means over seeds with standard errors and the theory columns -> list of dicts
    (keys SUMMARY_FIELDS), sorted by phi then M.  rows: dicts with keys SAMPLE_FIELDS.
    """
    groups = {}
    for r in rows:
        groups.setdefault((float(r["phi"]), int(r["M"])), []).append(r)
    out = []
    for (phi, M), rs in sorted(groups.items()):
        u0, e0 = _mean_err([r["U_over_U0"] for r in rs])
        us, es = _mean_err([r["U_over_USt"] for r in rs])
        th = theory_columns(phi, kind)
        shift = float(finite_box_shift(phi, M))
        out.append(
            dict(
                phi=phi,
                M=M,
                seeds=len(rs),
                U_over_U0=u0,
                U_over_U0_err=e0,
                U_over_USt=us,
                U_over_USt_err=es,
                U0_over_USt=float(np.mean([r["U0"] / r["U_St"] for r in rs])),
                batchelor_box=th["batchelor"] - shift,
                hayakawa_ichiki_box=th["hayakawa_ichiki"] - shift,
                finite_box_shift=shift,
                **th,
            )
        )
    return out


def fit_line(x, y, err=None):
    """Least-squares line y = a + b x -> (a, b, a_err, b_err).

    With errors (all finite and > 0) the points are weighted by 1/err^2 and the parameter errors
    are those of the covariance (X^T W X)^-1, scaled by max(1, sqrt(chi^2/dof)) when dof > 0;
    without, the errors come from the residual scatter (NaN when there are only two points).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2 or np.unique(x).size < 2:
        raise ValueError(f"a line needs two distinct x values, got {x.tolist()}")
    weighted = err is not None and np.all(np.isfinite(err)) and np.all(np.asarray(err) > 0)
    w = 1.0 / np.asarray(err, dtype=float) ** 2 if weighted else np.ones_like(x)
    X = np.stack([np.ones_like(x), x], axis=1)
    A = X.T @ (w[:, None] * X)
    coef = np.linalg.solve(A, X.T @ (w * y))
    dof = x.size - 2
    chi2 = float(np.sum(w * (y - X @ coef) ** 2))
    cov = np.linalg.inv(A)
    if weighted:
        cov = cov * (max(1.0, chi2 / dof) if dof > 0 else 1.0)
    else:
        cov = cov * (chi2 / dof if dof > 0 else float("nan"))
    a, b = coef
    return float(a), float(b), float(math.sqrt(cov[0, 0])), float(math.sqrt(cov[1, 1]))


def extrapolate(summary, kind):
    """Extrapolate U_sed to the infinite system per phi.

    Per phi with at least two body numbers: the fit U(M) = U_inf + b M^(-1/3) of U/U0 and of
    U/U_St -> list of dicts (keys EXTRAPOLATION_FIELDS).
    """
    out = []
    for phi in sorted({s["phi"] for s in summary}):
        ss = [s for s in summary if s["phi"] == phi]
        if len({s["M"] for s in ss}) < 2:
            continue
        x = np.array([s["M"] for s in ss], dtype=float) ** (-1 / 3)
        a0, _, e0, _ = fit_line(x, [s["U_over_U0"] for s in ss], [s["U_over_U0_err"] for s in ss])
        a1, b1, e1, eb1 = fit_line(x, [s["U_over_USt"] for s in ss], [s["U_over_USt_err"] for s in ss])
        out.append(
            dict(
                phi=phi,
                M_values=" ".join(str(s["M"]) for s in ss),
                U_over_U0_inf=a0,
                U_over_U0_inf_err=e0,
                U_over_USt_inf=a1,
                U_over_USt_inf_err=e1,
                slope_USt=b1,
                slope_USt_err=eb1,
                slope_theory=-FINITE_BOX_COEFFICIENT * phi ** (1 / 3),
                **theory_columns(phi, kind),
            )
        )
    return out
