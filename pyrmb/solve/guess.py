"""The initial guess of a mobility solve: earlier solutions extrapolated in time.

Along a trajectory the solution x(t) = (lambda, U) of the saddle system changes smoothly, so
the solutions x_k of the last K + 1 solves at distinct times t_k (K = ``order``) give the
guess of the solve at t by Lagrange extrapolation (docs/numerics.md#initial-guess):

    x_guess(t) = sum_k l_k(t) x_k,  l_k(t) = prod_{j != k} (t - t_j) / (t_k - t_j).

K = 0 is the plain warm start (the last solution).  The extrapolation is used only for a
solve ahead of the newest time by at most MAX_REACH times the span of the stored times; any
other solve (the same time again, a time behind, a jump) starts from the last solution.  The
guess changes only where GMRES starts, not the tolerance it stops at.
"""

import numpy as np

__all__ = ["SolutionHistory", "GUESS_ORDER", "MAX_REACH", "lagrange_weights"]

#: Default order K of the extrapolation (-rmb_guess_order): quadratic, from the last three
#: solves (measured in docs/performance.md#initial-guess-and-relaxed-states).
GUESS_ORDER = 2
#: Largest orders accepted (-rmb_guess_order).
MAX_ORDER = 3
#: Extrapolate only to t_new - t_newest <= MAX_REACH (t_newest - t_oldest): one step ahead of
#: a history of one (K = 1) or more steps, never a jump the history does not cover.
MAX_REACH = 1.0


def lagrange_weights(times, t):
    """Weights l_k(t) of the Lagrange polynomial through the nodes times at t.

    Parameters
    ----------
    times : sequence of float, length n >= 1
        Distinct nodes t_k (simulation units).
    t : float
        Where to evaluate.

    Returns
    -------
    ndarray of float, shape (n,)
        l_k(t); sum_k l_k(t) p(t_k) = p(t) for every polynomial p of degree < n.
    """
    ts = np.asarray(times, dtype=float)
    w = np.ones(ts.size)
    for k in range(ts.size):
        for j in range(ts.size):
            if j != k:
                w[k] *= (t - ts[j]) / (ts[k] - ts[j])
    return w


class SolutionHistory:
    """The solutions of the last ``order + 1`` solves at distinct times, on this rank.

    Parameters
    ----------
    order : int
        K, the degree of the extrapolation, 0 <= K <= MAX_ORDER (0: keep only the last solve).

    Attributes
    ----------
    entries : list of (float, ndarray (n, 3), ndarray (m, 6))
        (t_k, lambda_k, U_k) of the local blobs and bodies, oldest first; at most one per time
        (a later solve at the same time replaces it).  The arrays are never written in place.
    """

    def __init__(self, order=GUESS_ORDER):
        order = int(order)
        if not 0 <= order <= MAX_ORDER:
            raise ValueError(f"extrapolation order {order}: allowed 0 to {MAX_ORDER}")
        self.order = order
        self.entries = []

    def record(self, t, lam, U):
        """Keep the solution (lam (n, 3), U (m, 6)) of a solve at time t (copies them)."""
        entry = (float(t), np.array(lam, dtype=float), np.array(U, dtype=float))
        if self.entries and self.entries[-1][0] == entry[0]:
            self.entries[-1] = entry
        else:
            self.entries = (self.entries + [entry])[-(self.order + 1) :]

    def guess(self, t):
        """The extrapolated guess (lam, U) at time t, or None (start from the last solution).

        Parameters
        ----------
        t : float
            Time of the coming solve (simulation units).

        Returns
        -------
        (ndarray (n, 3), ndarray (m, 6)) or None
            sum_k l_k(t) x_k over the stored solutions, when there are at least two and
            0 < t - t_newest <= MAX_REACH (t_newest - t_oldest); else None.
        """
        if len(self.entries) < 2:
            return None
        times = [e[0] for e in self.entries]
        ahead, span = t - times[-1], times[-1] - times[0]
        if not 0.0 < ahead <= MAX_REACH * span:
            return None
        w = lagrange_weights(times, t)
        lam = sum(c * e[1] for c, e in zip(w, self.entries))
        U = sum(c * e[2] for c, e in zip(w, self.entries))
        return lam, U

    def snapshot(self):
        """The entries as they are now (a list; the arrays are shared, never written)."""
        return list(self.entries)

    def restore(self, entries):
        """Continue from entries (t, lam, U) of an earlier ``snapshot`` (the newest K + 1 kept)."""
        self.entries = []
        for t, lam, U in entries:
            self.record(t, lam, U)
