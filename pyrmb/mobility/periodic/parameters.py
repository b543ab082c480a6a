"""Spectral Ewald parameters from one tolerance (docs/numerics.md#parameters-from-one-tolerance).

Given the relative tolerance eps of M F, each error source gets a budget, a fraction of eps
(``RECIPE``; ``es_window.ES_RECIPE`` for the ES window), aimed at about half of eps: the measured
error of M F is 0.09-0.55 eps (docs/numerics.md#parameters-from-one-tolerance):

- s from Hs(2 xi s) = (1 + s^2) exp(-s^2) = eps/10 (above sqrt(ln 1/eps)); the grid resolves
  k_c = 2 xi s.
- Grid: M_g = the smallest 2^a 3^b 5^c with M_g >= k_c L/pi + 2 (the Nyquist planes are zeroed,
  so the largest wavenumber kept on each axis, (M_g/2 - 1) 2 pi/L, is at least k_c).
- Gaussian: truncation at m standard deviations with erfc(m/sqrt 2) = 1.5 eps; width
  sigma = 1.1 h sqrt(2 ln(1/(0.3 eps)))/(2 pi), 10% wider than the narrowest Gaussian whose
  aliasing error exp(-2 pi^2 sigma^2/h^2) is 0.3 eps (the 10 % lowers the error of M F about
  5-fold); support P = 2 ceil(m sigma/h) + 1 nodes (7, 9, 11, 15 for 1e-3, 1e-4, 1e-6, 1e-8);
  eta_g = 4 xi^2 sigma^2 (about 0.45-0.6, always < 1).
- ES window (``window="es"``, ``es_window``): support P = w nodes and shape beta from the aliasing
  bound of ``es_window.es_candidates`` <= 0.3 eps, on the grid M_g = next_smooth(u k_c L/pi + 2)
  with the upsampling u >= 1 of that bound; among the smallest support and the next two, the one
  of lowest predicted cost (w = 5 at 1e-3, 6 at 1e-4, 8 at 1e-6, 10 at 1e-8 for 125 bodies).
- r_c: the smallest r beyond which the real kernel |F|, |G| < 0.02 (1.5 eps) mu0 (scanned, see
  ``realspace.cutoff_radius``; the naive s/xi underestimates because the tail is shifted by ~2a).
- xi: given (-rmb_ewald_xi; r_c >= L/2 is then an error), else
  max(1.15 rho^(1/3), (s + 1)/(0.45 L)) (rho the blob number density), raised further if needed
  so that r_c stays below L/2 (where 2a alone exceeds ~L/4, e.g. one blob with a/L = 0.4, the
  real-space sum runs over all periodic images instead), then the candidate of lowest predicted cost
  (``predicted_cost_ms``, constants ``COST_NS`` measured on the development machine) among
  0.6 ... 1.45 times it; with the ES window, the xi the Gaussian recipe picks (COST_NS was
  measured with the Gaussian; docs/numerics.md#es-window).  ``PeriodicRPY.tune`` times a few xi
  instead.
"""

import math
import os
from dataclasses import dataclass, field

from scipy.special import erfcinv

from pyrmb.errors import UserError
from pyrmb.mobility.periodic.es_window import es_candidates
from pyrmb.mobility.periodic.pairlist import SKIN_OVER_RC, SLOT_BYTES
from pyrmb.mobility.periodic.realspace import cutoff_radius

__all__ = ["EwaldParameters", "choose_parameters", "next_smooth", "check_box", "WINDOWS"]

#: The spreading windows (-rmb_ewald_window): the truncated Gaussian and the ES kernel
#: (docs/numerics.md#es-window).
WINDOWS = ("gaussian", "es")

# Measured on the (shared, loaded) 2-core development machine, ns per unit of work on one core:
# per real-space pair entry, per node and component of spreading + interpolation, per
# 2.5 n log2 n of one real FFT of n nodes.
COST_NS = {"pair": 6.0, "grid": 1.6, "fft": 0.35}


def next_smooth(n):
    """Smallest integer >= n of the form 2^a 3^b 5^c."""
    n = max(int(math.ceil(n)), 1)
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1:
            return n
        n += 1


def check_box(L, extent):
    """A body of largest extent (diameter) `extent` must fit in the box."""
    if not L > extent:
        raise UserError(
            f"box side L = {L:g} is smaller than a body (extent {extent:g}): "
            "increase -rmb_L or lower -rmb_phi"
        )


@dataclass(frozen=True)
class EwaldParameters:
    """The spectral Ewald parameters of one box and tolerance.

    Attributes
    ----------
    L : float
        Box side (units of R).
    radii : tuple of float
        Blob radii of the species.
    eta : float
        Viscosity.
    tol : float
        Relative tolerance of M F.
    xi : float
        Ewald splitting parameter; `xi_given` when it came from -rmb_ewald_xi.
    M : int
        Grid points per axis; P the window's support (nodes per axis), m the Gaussian's
        truncation (standard deviations), sigma its width (R), eta_g the shape factor
        4 xi^2 sigma^2 (0 for the ES window).
    r_c : float
        Real-space cutoff radius.
    n_blobs : int
        Number of blobs.
    cost_ms : dict
        Predicted cost split of one product (ms, ``predicted_cost_ms``).
    window : str
        "gaussian" or "es"; beta the ES shape parameter and u its upsampling (the grid's
        Nyquist wavenumber pi/h >= u k_c), 0 and 1 for the Gaussian.
    """

    L: float
    radii: tuple
    eta: float
    tol: float
    xi: float
    xi_given: bool
    M: int
    P: int
    m: float
    sigma: float
    eta_g: float
    r_c: float
    n_blobs: int
    cost_ms: dict = field(default_factory=dict)
    window: str = "gaussian"
    beta: float = 0.0
    u: float = 1.0

    @property
    def h(self):
        return self.L / self.M

    @property
    def n_pairs(self):
        rho = self.n_blobs / self.L**3
        return self.n_blobs * max(rho * 4.0 * math.pi / 3.0 * self.r_c**3, 0.0)

    def as_dict(self):
        return {
            "L": self.L,
            "radii": list(self.radii),
            "eta": self.eta,
            "tol": self.tol,
            "xi": self.xi,
            "xi_given": self.xi_given,
            "M_grid": self.M,
            "P": self.P,
            "m": self.m,
            "sigma": self.sigma,
            "eta_g": self.eta_g,
            "r_c": self.r_c,
            "h": self.h,
            "n_blobs": self.n_blobs,
            "pairs_est": self.n_pairs,
            "cost_ms": dict(self.cost_ms),
            "window": self.window,
            "beta": self.beta,
            "upsampling": self.u,
        }


def predicted_cost_ms(n, M, P, n_pairs, n_species, nranks=1):
    """Rough cost split of one product (ms), with the COST_NS constants."""
    fft = 2 * 3 * n_species * 2.5 * M**3 * math.log2(max(M**3, 2)) * COST_NS["fft"]
    grid = 3 * n * P**3 * COST_NS["grid"]
    real = n_pairs * COST_NS["pair"]
    c = {
        "real": real * 1e-6 / nranks,
        "spread": 0.5 * grid * 1e-6 / nranks,
        "fft": fft * 1e-6 / nranks,
        "interp": 0.5 * grid * 1e-6 / nranks,
    }
    c["total"] = sum(c.values())
    return c


#: The budgets of the error sources, as fractions of the tolerance eps: wave cut-off
#: Hs(k_c) = k_tol eps; Gaussian truncation erfc(m/sqrt 2) = m_tol eps and aliasing
#: exp(-2 pi^2 sigma0^2/h^2) = alias_tol eps with sigma = sigma_factor sigma0; real-space cut-off
#: at the kernel level realspace.RC_FACTOR rc_tol eps mu0.  Before the recipe aimed at the tolerance, m_tol, alias_tol and
#: rc_tol were 1, 0.1 and 1 and the measured error of M F was 0.05-0.2 eps; with these it is
#: 0.09-0.55 eps over the relaxed states of studies/bench/states (sphere42 and cube125 at phi 0.1
#: and 0.4), both windows, random forces and gravity, eps 1e-3 to 1e-8
#: (docs/numerics.md#parameters-from-one-tolerance, tests/mobility/test_ewald_tolerance.py).  Every budget
#: 5x the old one gave up to 1.6 eps with the Gaussian (its support P drops by 2 nodes) and
#: 1.07 eps with ES (gravity, spheres at phi 0.4: the real-space truncation adds up coherently);
#: k_tol 0.3 gave 0.76 eps with the Gaussian (spheres at phi 0.1, 1e-8: M 60 -> 54).
RECIPE = {"sigma_factor": 1.1, "m_tol": 1.5, "alias_tol": 0.3, "k_tol": 0.1, "rc_tol": 1.5}


def _kcut_s(tol):
    """The s with Hs(2 xi s) = (1 + s^2) exp(-s^2) = k_tol * tol."""
    s2 = math.log(1.0 / tol)
    for _ in range(50):
        s2 = math.log((1.0 + s2) / (RECIPE["k_tol"] * tol))
    return math.sqrt(s2)


def _grids_for(xi, tol, L, window="gaussian"):
    """Candidate grids (M, P, m, sigma, eta_g, beta, u) of the window for xi, tol and L.

    Gaussian: one candidate (beta = 0, u = 1).  ES: one per ``es_window.es_candidates`` support
    P = w, on the grid M = next_smooth(u k_c L/pi + 2) (m = sigma = eta_g = 0).
    """
    s = _kcut_s(tol)
    if window == "es":
        return [
            (max(next_smooth(u * 2.0 * xi * s * L / math.pi + 2.0), 8), w, 0.0, 0.0, 0.0, beta, u)
            for w, beta, u in es_candidates(tol, s)
        ]
    if window != "gaussian":
        raise UserError(f"unknown Ewald window {window!r}: one of {', '.join(WINDOWS)}")
    M = next_smooth(2.0 * xi * s * L / math.pi + 2.0)
    M = max(M, 8)
    h = L / M
    m = math.sqrt(2.0) * erfcinv(tol * RECIPE["m_tol"])
    alias = math.sqrt(2.0 * math.log(1.0 / (RECIPE["alias_tol"] * tol))) / (2.0 * math.pi)
    sigma = RECIPE["sigma_factor"] * h * alias
    P = 2 * int(math.ceil(m * sigma / h)) + 1
    eta_g = 4.0 * xi * xi * sigma * sigma
    return [(M, P, float(m), sigma, eta_g, 0.0, 1.0)]


def _memory_limit():
    try:
        return 0.5 * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8e9


def grid_bytes(M, n_species, P, nranks=1, replicated=False):
    """Bytes per rank of the grid arrays (spread grid, transforms, FFTW buffers)."""
    planes = M if replicated else M / nranks + 2 * (P // 2)
    real = n_species * 3 * planes * M * M * 8
    cplx = n_species * 3 * (M if replicated else M / nranks) * M * (M // 2 + 1) * 16
    return real + cplx + 3 * (M if replicated else M / nranks) * M * M * 8


#: The largest Ewald tolerance the recipe is made for: tolerances are in (0, TOL_MAX]
#: (docs/numerics.md#parameters-from-one-tolerance).
TOL_MAX = 0.1


class ToleranceError(UserError, ValueError):
    """An Ewald tolerance outside (0, TOL_MAX], carried as ``tol``.

    A ValueError of the value; also a UserError whose text names -rmb_ewald_tol, as the other
    errors of this package name their option (tests/mobility/test_periodic_errors.py).
    """

    def __init__(self, tol):
        super().__init__(f"-rmb_ewald_tol {tol:g} is outside (0, {TOL_MAX:g}]")
        self.tol = tol


def check_tolerance(tol):
    """The one range check of the Ewald tolerance: ToleranceError unless 0 < tol <= TOL_MAX."""
    if not (0.0 < tol <= TOL_MAX):
        raise ToleranceError(tol)


def choose_parameters(
    L,
    radii,
    tol,
    n_blobs,
    eta=1.0,
    xi=None,
    nranks=1,
    replicated=False,
    memory_limit=None,
    window="gaussian",
):
    """EwaldParameters for box L, blob radii, tolerance tol and n_blobs blobs in all.

    ``window`` is "gaussian" or "es" (``WINDOWS``); the other arguments are those of
    ``PeriodicRPY``.
    """
    check_tolerance(tol)
    radii = tuple(sorted(set(float(a) for a in radii)))
    if not radii or min(radii) <= 0.0:
        raise UserError("blob radii must be positive")
    amax = max(radii)
    if not L > 2.0 * amax:
        raise UserError(
            f"box side L = {L:g} is smaller than a blob (diameter {2 * amax:g}): "
            "increase -rmb_L or lower -rmb_phi"
        )
    if xi is not None and not xi > 0.0:
        raise UserError(f"-rmb_ewald_xi {xi:g} must be positive")
    n_blobs = max(int(n_blobs), 1)
    ns = len(radii)
    s = math.sqrt(math.log(1.0 / tol))
    rho = n_blobs / L**3

    def build(x):
        rc = cutoff_radius(x, radii, RECIPE["rc_tol"] * tol, eta)
        best = None
        for M, P, m, sigma, eta_g, beta, u in _grids_for(x, tol, L, window):
            p = EwaldParameters(L, radii, eta, tol, x, xi is not None, M, P, m, sigma, eta_g, rc, n_blobs)
            cost = predicted_cost_ms(n_blobs, M, P, p.n_pairs, ns, nranks)
            if best is None or cost["total"] < best.cost_ms["total"]:
                best = EwaldParameters(
                    L,
                    radii,
                    eta,
                    tol,
                    x,
                    xi is not None,
                    M,
                    P,
                    m,
                    sigma,
                    eta_g,
                    rc,
                    n_blobs,
                    cost,
                    window,
                    beta,
                    u,
                )
        return best

    if xi is not None:
        p = build(float(xi))
        if p.r_c >= 0.5 * L:
            raise UserError(
                f"real-space cut-off r_c = {p.r_c:.4g} >= L/2 = {0.5 * L:.4g} with "
                f"-rmb_ewald_xi {xi:g}: raise -rmb_ewald_xi (or -rmb_L)"
            )
    elif window != "gaussian":
        # ES: the split of the Gaussian recipe (COST_NS was measured with the Gaussian; with ES the
        # model picked a smaller xi whose extra real-space pairs cost more than the smaller grid
        # saved, docs/numerics.md#es-window), then the cheapest ES support at that xi.
        gauss = choose_parameters(L, radii, tol, n_blobs, eta, None, nranks, replicated, memory_limit)
        p = build(gauss.xi)
    else:
        x0 = max(1.15 * rho ** (1.0 / 3.0), (s + 1.0) / (0.45 * L))
        p = build(x0)
        for _ in range(12):  # small boxes: keep r_c below L/2 if possible
            if p.r_c < 0.5 * L or p.r_c - 2.0 * amax < 0.25 * L:
                break
            p = build(p.xi * 1.25)
        best = p
        for f in (0.6, 0.7, 0.85, 1.2, 1.45):  # cost balance among neighbours
            x = p.xi * f
            if f < 1.0 and x < (s + 1.0) / (0.45 * L):
                continue
            q = build(x)
            if q.r_c < 0.5 * L and q.cost_ms["total"] < best.cost_ms["total"]:
                best = q
        p = best
    limit = _memory_limit() if memory_limit is None else memory_limit
    # real-space candidate slots: (1 + skin/r_c)^3 per pair (docs/numerics.md#real-space-pair-lists)
    need = (
        grid_bytes(p.M, ns, p.P, nranks, replicated)
        + p.n_pairs / nranks * SLOT_BYTES * (1.0 + SKIN_OVER_RC) ** 3
    )
    if need > limit:
        raise UserError(
            f"the Ewald grid {p.M}^3 and {p.n_pairs:.3g} real-space pairs need "
            f"{need / 1e9:.3g} GB per rank (limit {limit / 1e9:.3g} GB): loosen "
            "-rmb_ewald_tol or change -rmb_ewald_xi, or use more ranks"
        )
    return p
