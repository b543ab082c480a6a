"""Hindered settling laws and the guides drawn beside the phi sweeps.

The formulas and their sources are in docs/numerics.md#settling-laws and
docs/validation.md#hindered-settling (``tests/analysis/test_analysis.py::test_settling_laws`` asserts
them).  Plain numpy; no trajectory access.
"""

from __future__ import annotations

import math

import numpy as np

from pyrmb.errors import UserError

__all__ = [
    "BATCHELOR_SLOPE",
    "HAYAKAWA_ICHIKI_COEFFICIENT",
    "PAPER_RICHARDSON_ZAKI_N",
    "SQRT_PHI_GUIDE_PHI_MAX",
    "SQRT_PHI_INSET_PHI_MAX",
    "batchelor",
    "hayakawa_ichiki",
    "richardson_zaki",
    "fit_richardson_zaki",
    "sqrt_phi_guide",
    "upward_fraction_gaussian",
]

#: Batchelor (1972): U/U0 = 1 - 6.55 phi for dilute random spheres (docs/validation.md#hindered-settling).
BATCHELOR_SLOPE = 6.55
#: Hayakawa & Ichiki (1995): the 1.492 of (1-phi)^3 / (1 + 2 phi + 1.492 phi (1-phi)^3)
#: (docs/validation.md#hindered-settling).
HAYAKAWA_ICHIKI_COEFFICIENT = 1.492
#: The sigma ~ phi^(1/2) guide is fitted to points with phi <= 0.04, the range in which the paper
#: sees that growth (docs/numerics.md#settling-laws, docs/validation.md#the-papers-results).
SQRT_PHI_GUIDE_PHI_MAX = 0.04
#: The inset of the paper's velocity-fluctuation figure shows sigma against phi^(1/2) for
#: phi <= 0.1 (its fig. 6).
SQRT_PHI_INSET_PHI_MAX = 0.1
#: The Richardson-Zaki exponents n of U/U0 = (1 - phi)^n that the paper fits over its whole phi
#: range, per body model (docs/validation.md#hindered-settling); drawn beside ours.
PAPER_RICHARDSON_ZAKI_N = {"sphere42": 5.9, "cube125": 6.2}


def batchelor(phi):
    """Batchelor's dilute law U/U0 = 1 - 6.55 phi.

    Parameters
    ----------
    phi : float or array_like
        Volume fraction.

    Returns
    -------
    ndarray, shape of ``phi``
        U/U0.
    """
    return 1.0 - BATCHELOR_SLOPE * np.asarray(phi, dtype=np.float64)


def hayakawa_ichiki(phi):
    """Hayakawa & Ichiki's U/U0 = (1-phi)^3 / (1 + 2 phi + 1.492 phi (1-phi)^3).

    Parameters
    ----------
    phi : float or array_like
        Volume fraction.

    Returns
    -------
    ndarray, shape of ``phi``
        U/U0.
    """
    p = np.asarray(phi, dtype=np.float64)
    return (1 - p) ** 3 / (1 + 2 * p + HAYAKAWA_ICHIKI_COEFFICIENT * p * (1 - p) ** 3)


def richardson_zaki(phi, n):
    """Richardson & Zaki's U/U0 = (1 - phi)^n.

    Parameters
    ----------
    phi : float or array_like
        Volume fraction.
    n : float
        Exponent.

    Returns
    -------
    ndarray, shape of ``phi``
        U/U0.
    """
    return (1.0 - np.asarray(phi, dtype=np.float64)) ** n


def fit_richardson_zaki(phi, U, U_err=None) -> tuple[float, float]:
    """Least-squares fit of log U = n log(1 - phi), through the origin.

    With errors of U the points are weighted by 1/sigma_log^2 (sigma_log = U_err / U) and the
    error of n is 1/sqrt(sum w x^2) times max(1, sqrt(chi^2/dof)); without errors it comes from
    the scatter of the residuals.

    Parameters
    ----------
    phi : array_like, shape (P,)
        Volume fractions; only points with 0 < phi < 1 and U > 0 are used.
    U : array_like, shape (P,)
        U_sed/U0 at those volume fractions.
    U_err : array_like, shape (P,), optional
        Standard errors of U; the fit is weighted only when all used ones are finite and > 0.

    Returns
    -------
    n : float
        The exponent.
    n_err : float
        Its standard error (NaN from one point).

    Raises
    ------
    UserError
        No usable point.
    """
    phi = np.asarray(phi, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    ok = (phi > 0) & (phi < 1) & (U > 0)
    if not np.any(ok):
        raise UserError("Richardson-Zaki fit needs points with 0 < phi < 1 and U_sed > 0")
    x = np.log1p(-phi[ok])
    y = np.log(U[ok])
    weighted = (
        U_err is not None and np.all(np.isfinite(np.asarray(U_err)[ok])) and np.all(np.asarray(U_err)[ok] > 0)
    )
    w = (U[ok] / np.asarray(U_err)[ok]) ** 2 if weighted else np.ones_like(x)
    sxx = np.sum(w * x * x)
    n = float(np.sum(w * x * y) / sxx)
    m = x.size
    if m < 2:
        return n, float("nan")
    chi2 = float(np.sum(w * (y - n * x) ** 2))
    if weighted:
        err = math.sqrt(1.0 / sxx) * max(1.0, math.sqrt(chi2 / (m - 1)))
    else:
        err = math.sqrt(chi2 / (m - 1) / sxx)
    return n, float(err)


def sqrt_phi_guide(phi, sigma, phi_max: float = SQRT_PHI_GUIDE_PHI_MAX) -> float:
    """Prefactor C of the guide C phi^(1/2) drawn beside sigma_par and sigma_perp.

    Parameters
    ----------
    phi : array_like, shape (P,)
        Volume fractions.
    sigma : array_like, shape (P,)
        sigma_par or sigma_perp (dimensionless) at those volume fractions.
    phi_max : float
        C is the mean of sigma/phi^(1/2) over the points with phi <= phi_max (the most dilute
        point if there is none).

    Returns
    -------
    float
        C (NaN when no point has a finite sigma and phi > 0).
    """
    phi = np.asarray(phi, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    ok = np.isfinite(sigma) & (phi > 0)
    if not np.any(ok):
        return float("nan")
    sel = ok & (phi <= phi_max)
    if not np.any(sel):
        sel = ok & (phi == phi[ok].min())
    return float(np.mean(sigma[sel] / np.sqrt(phi[sel])))


def upward_fraction_gaussian(mean_w, sd_w) -> float:
    """Per cent of a Gaussian settling speed w ~ N(mean, sd) below zero: 100 Phi(-mean/sd).

    Parameters
    ----------
    mean_w : float
        Mean settling speed (any unit).
    sd_w : float
        Its standard deviation (same unit), > 0.

    Returns
    -------
    float
        The percentage of bodies moving against gravity, in [0, 100].
    """
    return 50.0 * math.erfc(mean_w / (sd_w * math.sqrt(2.0)))
