"""The "exponential of semicircle" (ES) spreading window (docs/numerics.md#es-window).

The window of half-width alpha = w h/2 (support w grid nodes per axis, spacing h) is, per axis,

    phi(x) = exp(beta (sqrt(1 - (x/alpha)^2) - 1))  for |x| <= alpha,  0 outside,

the kernel of FINUFFT (Barnett, Magland and af Klinteberg, SIAM J. Sci. Comput. 41 (2019)
C479) and of the spectral Ewald method of Shamshirgar, Bagge and Tornberg (J. Chem. Phys. 154
(2021) 164109).  It has no closed-form Fourier transform; the transform

    Phi(k) = int phi(x) e^{-i k x} dx = 2 alpha int_0^1 phi_1(z) cos(k alpha z) dz

(phi_1(z) = exp(beta (sqrt(1 - z^2) - 1))) is computed by Gauss-Legendre quadrature in theta,
z = sin(theta) (``es_fourier``), and the
wave space divides by Phi(kx)^2 Phi(ky)^2 Phi(kz)^2 (``wavespace``).

Parameters from the tolerance eps (``es_candidates``): with s the wave cut-off of
``parameters`` (Hs(2 xi s) = eps/10) and the grid's Nyquist wavenumber pi/h = u 2 xi s (u >= 1
the upsampling over the Nyquist grid of k_c = 2 xi s), the aliasing of spreading and of
interpolation at a mode whose largest component is k = kappa pi/h (0 <= kappa <= 1) is bounded,
relative to the exact term, by

    E(kappa) = Hs(kappa u s) sum_{j = +-1, +-2} |Phi((kappa + 2 j) pi/h)| / Phi(kappa pi/h),

a function of kappa, w, beta, u and s alone (Phi(k pi/h) depends on k alpha = kappa pi w/2).
For each support w and beta = (beta/w) w with beta/w on the grid ES_RECIPE["beta_over_w"], the
smallest u on a grid with max_kappa E <= ES_RECIPE["alias_tol"] eps is found; the smallest w for
which u <= ES_RECIPE["u_max"] exists and the next ES_RECIPE["extra_w"] supports (each with its
best beta) are the candidates, among which ``choose_parameters`` keeps the one of lowest
predicted cost.
"""

import math
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.polynomial.legendre import leggauss

__all__ = ["es_fourier", "es_candidates", "es_weights", "es_deconvolution", "ES_RECIPE"]

#: Calibrated against the classical Ewald reference (tests/mobility/ewald_reference.py,
#: tests/mobility/test_periodic_es.py) and the tight product (tests/mobility/test_ewald_tolerance.py): with
#: alias_tol 0.3 (0.1 before the recipe aimed at the tolerance) and the budgets of parameters.RECIPE the error of M F is
#: 0.09-0.41 eps (docs/numerics.md#parameters-from-one-tolerance).
ES_RECIPE = {
    "alias_tol": 0.3,  # max_kappa E <= alias_tol * eps
    "u_max": 1.6,  # largest upsampling considered for the smallest support
    "extra_w": 2,  # candidates: the smallest support and the next extra_w
    "beta_over_w": tuple(np.round(np.arange(1.5, 2.51, 0.1), 2)),
    "u_step": 0.01,
}

#: Gauss-Legendre nodes on [0, pi/2] of the transform: Q_BASE + Q_PER (w + beta) (tests check that
#: doubling them changes Phi_1 by < 1e-13 Phi_1(0) on the band).
Q_BASE, Q_PER = 24, 2

#: The support search starts at ceil(0.8 log10(1/eps)) nodes (below the smallest support that
#: meets the bound at every tolerance of docs/numerics.md#es-window).
W_START_PER_DIGIT = 0.8


@lru_cache(maxsize=None)
def _legendre(n):
    """Gauss-Legendre nodes and weights of n points on [0, pi/2]."""
    t, c = leggauss(n)
    return 0.25 * math.pi * (t + 1.0), 0.25 * math.pi * c


def es_fourier(y, w, beta, factor=1):
    """Phi_1(y) = 2 int_0^1 exp(beta (sqrt(1 - z^2) - 1)) cos(y z) dz.

    With z = sin(theta) the integrand exp(beta (cos(theta) - 1)) cos(y sin(theta)) cos(theta) on
    [0, pi/2] is analytic (the square-root end point is gone), so Gauss-Legendre converges
    exponentially; Q_BASE + Q_PER (w + beta) nodes.

    Parameters
    ----------
    y : array_like of float
        Dimensionless wavenumbers k alpha (k in 1/R, alpha = w h/2 the half-width in R).
    w : int
        Support in nodes (only sets the number of quadrature nodes).
    beta : float
        Shape parameter.
    factor : int
        Multiplies the number of quadrature nodes (convergence checks).

    Returns
    -------
    ndarray of float, shape of y
        The transform of the unit-half-width window; Phi(k) = alpha Phi_1(k alpha).
    """
    y = np.asarray(y, dtype=float)
    th, c = _legendre(factor * (Q_BASE + int(math.ceil(Q_PER * (w + beta)))))
    ph = c * np.exp(beta * (np.cos(th) - 1.0)) * np.cos(th)
    return 2.0 * (np.cos(np.multiply.outer(y, np.sin(th))) * ph).sum(axis=-1)  # row by row


def _hs(t):
    return (1.0 + t * t) * np.exp(-t * t)


_KAPPA = np.linspace(0.0, 1.0, 129)
_ALIASES = (-2, -1, 1, 2)


def _ratio(w, beta):
    """sum_{j != 0} |Phi((kappa + 2j) pi/h)| / Phi(kappa pi/h) on _KAPPA (inf where Phi <= 0)."""
    y0 = _KAPPA * math.pi * w / 2.0
    ys = np.concatenate([y0] + [(_KAPPA + 2 * j) * math.pi * w / 2.0 for j in _ALIASES])
    ph = es_fourier(ys, w, beta).reshape(len(_ALIASES) + 1, _KAPPA.size)
    a = np.abs(ph[1:]).sum(axis=0)
    with np.errstate(divide="ignore"):
        return np.where(ph[0] > 0.0, a / np.where(ph[0] > 0.0, ph[0], 1.0), np.inf)


def _smallest_u(R, s, target):
    """The smallest u on the grid 1, 1 + u_step, ..., u_max with max Hs(kappa u s) R <= target."""
    us = np.arange(1.0, ES_RECIPE["u_max"] + 1e-9, ES_RECIPE["u_step"])
    E = np.max(_hs(np.multiply.outer(us, _KAPPA) * s) * R, axis=1)
    ok = np.nonzero(E <= target)[0]
    return round(float(us[ok[0]]), 2) if ok.size else None


@lru_cache(maxsize=64)
def es_candidates(tol, s):
    """Candidate ES windows for tolerance tol and wave cut-off s: tuple of (w, beta, u).

    Parameters
    ----------
    tol : float
        Relative tolerance eps of M F.
    s : float
        Wave cut-off, k_c = 2 xi s (``parameters._kcut_s``).

    Returns
    -------
    tuple of (int, float, float)
        Support w (nodes per axis), shape beta and upsampling u (pi/h >= u k_c) of the smallest
        support whose bound holds with u <= U_MAX and of the next ``extra_w`` supports, each with
        the beta/w of the grid that allows the smallest u.
    """
    target = ES_RECIPE["alias_tol"] * tol
    out = []
    w_start = max(2, int(math.ceil(W_START_PER_DIGIT * math.log10(1.0 / tol))))
    for w in range(w_start, 64):
        best = None
        for bw in ES_RECIPE["beta_over_w"]:
            u = _smallest_u(_ratio(w, bw * w), s, target)
            if u is not None and (best is None or u < best[1]):
                best = (bw * w, u)
        if best is not None:
            out.append((w, float(best[0]), best[1]))
        if len(out) > ES_RECIPE["extra_w"]:
            break
    if not out:
        raise ValueError(f"no ES window meets tolerance {tol:g}")
    return tuple(out)


def es_deconvolution(k, h, w, beta):
    """1/Phi(k)^2 per axis: the deconvolution of spreading and interpolation (1/R^2 units).

    Parameters
    ----------
    k : ndarray of float, shape (n,)
        Wavenumbers along one axis (1/R), |k| <= pi/h.
    h : float
        Grid spacing (R).  w, beta : the window.

    Returns
    -------
    ndarray of float, shape (n,)
    """
    alpha = 0.5 * w * h
    ph = alpha * es_fourier(np.asarray(k, dtype=float) * alpha, w, beta)
    if np.any(ph <= 0.0):
        raise ValueError(f"ES window w = {w}, beta = {beta:g} has Phi <= 0 on the grid's band")
    return 1.0 / (ph * ph)


@njit(cache=True)
def _weights(x, L, M, h, W, beta, x0, wrap_x, wt, idx, centre):
    g = W // 2
    alpha = 0.5 * W * h
    for n in range(x.shape[0]):
        for d in range(3):
            xd = x[n, d] - L * math.floor(x[n, d] / L)
            i0 = int(math.floor(xd / h + 0.5))
            delta = xd - i0 * h  # in [-h/2, h/2): the blob relative to its nearest node
            i0 = i0 % M
            if d == 0:
                centre[n] = i0
            first = -g if (W % 2 == 1 or delta < 0.0) else 1 - g
            for p in range(W):
                z = ((first + p) * h - delta) / alpha
                t = max(1.0 - z * z, 0.0)
                wt[n, d, p] = math.exp(beta * (math.sqrt(t) - 1.0))
                if d == 0 and not wrap_x:
                    idx[n, d, p] = i0 - x0 + g + first + p
                else:
                    idx[n, d, p] = (i0 + first + p) % M


def es_weights(x, L, M, w, beta, x0=0, wrap_x=True):
    """ES weights (n, 3, w), node indices (n, 3, w) and the nearest x-node of every blob.

    The same layout as ``gridding.gaussian_weights``: the nodes of a blob lie within w//2 of its
    nearest node (odd w: the w nodes centred on it; even w: w/2 on the blob's side and w/2 - 1 on
    the other), so a slab needs w//2 ghost planes on each side.

    Parameters
    ----------
    x : ndarray of float, shape (n, 3)
        Blob positions (R).
    L : float
        Box side (R).  M : grid nodes per axis.  w : support (nodes).  beta : shape.
    x0 : int
        First global x-plane of the slab (wrap_x=False).
    wrap_x : bool
        False: x indices local to the slab extended by w//2 ghost planes.

    Returns
    -------
    w : ndarray (n, 3, w) of float; idx : ndarray (n, 3, w) of int32; centre : ndarray (n,) of int64
    """
    n = x.shape[0]
    wt = np.empty((n, 3, int(w)))
    idx = np.empty((n, 3, int(w)), dtype=np.int32)
    centre = np.empty(n, dtype=np.int64)
    x = np.ascontiguousarray(x, dtype=float)
    _weights(x, float(L), int(M), L / M, int(w), float(beta), int(x0), bool(wrap_x), wt, idx, centre)
    return wt, idx, centre
