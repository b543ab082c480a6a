"""What ``PeriodicRPY`` reports: phase timers (PETSc log events, seconds) and -rmb_ewald_view."""

import time

__all__ = ["PHASES", "Events", "describe", "view_text"]

#: The phases of one product (and of ``update``), in the order of ``PeriodicRPY.timings``.
PHASES = ("real", "spread", "fft", "scale", "interp", "comm")


class Events:
    """PETSc log events of the phases (petsc4py imported lazily: the entry point initialises).

    Attributes
    ----------
    t : dict of str to float
        Accumulated seconds per phase.
    n_apply : int
        Products counted by the backend.
    """

    def __init__(self):
        try:
            from petsc4py import PETSc

            self.ev = {
                p: PETSc.Log.Event(f"rmb_{n}")
                for p, n in zip(
                    PHASES, ("real_space", "spreading", "fft", "kscaling", "interpolation", "ewald_comm")
                )
            }
        except ImportError:  # pragma: no cover
            self.ev = {}
        self.t = dict.fromkeys(PHASES, 0.0)
        self.n_apply = 0
        self._t0 = {}

    def begin(self, p):
        """Start phase p (one of PHASES)."""
        if p in self.ev:
            self.ev[p].begin()
        self._t0[p] = time.perf_counter()

    def end(self, p):
        """End phase p and add its seconds to ``t[p]``."""
        self.t[p] += time.perf_counter() - self._t0[p]
        if p in self.ev:
            self.ev[p].end()

    def read(self, reset=False):
        """Accumulated seconds per phase and ``n_apply``; reset=True starts them again at 0."""
        t = dict(self.t)
        t["n_apply"] = self.n_apply
        if reset:
            self.t = dict.fromkeys(PHASES, 0.0)
            self.n_apply = 0
        return t


def describe(backend):
    """Layout, ranks and, once chosen, the parameters and pair counts of a ``PeriodicRPY`` (collective)."""
    d = {"layout": backend.layout, "ranks": backend.comm.size}
    if backend.params is not None:
        d.update(backend.params.as_dict())
        ready = backend._ready
        d["pairs"] = backend.pairs_total() if ready else None
        d["pairs_rigid"] = backend.rigid.n_pairs if ready and backend.rigid is not None else 0
        local = "halo" if backend.comm.size > 1 else "local"
        d["real_space"] = (local if backend.halo is not None else "gather") if ready else None
    return d


def view_text(d):
    """Human-readable lines of ``PeriodicRPY.describe()`` d with parameters (-rmb_ewald_view).

    Parameters
    ----------
    d : dict
        ``describe()`` once the parameters are chosen (``EwaldParameters.as_dict`` plus layout,
        ranks, pairs, real_space).

    Returns
    -------
    str
    """
    if "xi" not in d:
        return "periodic RPY (spectral Ewald): parameters chosen at the first update"
    c = d["cost_ms"]
    if d.get("window") == "es":
        window = f"ES window support P = {d['P']}, beta = {d['beta']:.4g}, upsampling {d['upsampling']:.2f}"
    else:
        window = f"Gaussian support P = {d['P']}, sigma = {d['sigma']:.4g}, eta_g = {d['eta_g']:.3f}"
    return "\n".join(
        [
            f"periodic RPY (positively split Ewald), layout {d['layout']}, {d['ranks']} rank(s)",
            f"  L = {d['L']:.6g}, blob radii {d['radii']}, eta = {d['eta']:g}, tol = {d['tol']:g}",
            f"  xi = {d['xi']:.6g} ({'given' if d['xi_given'] else 'automatic'}), "
            f"r_c = {d['r_c']:.6g}, grid {d['M_grid']}^3 (h = {d['h']:.4g}), " + window,
            f"  real-space pairs ~ {d['pairs_est']:.3g} (built: {d.get('pairs')}, {d.get('real_space')}; "
            f"{d.get('pairs_rigid', 0)} of them inside the rank's bodies, fixed)",
            f"  predicted ms per product: real {c['real']:.3g}, spreading {c['spread']:.3g}, "
            f"FFT {c['fft']:.3g}, interpolation {c['interp']:.3g}, total {c['total']:.3g}",
        ]
    )
