"""Near-contact structure of runs.

Near-contact structure of runs: g(r) peak position and height, the fraction of pairs closer
than 2R, and the smallest centre distance, over frames with t >= T0 (units of t_s).

    python studies/drift/contact.py T0 RUN_DIR ...
"""

import sys

import h5py
import numpy as np

DR = 0.02  # bin width of g(r), units of R
R_MAX = 4.0


def pair_distances(x, L):
    """Minimum-image centre distances of all pairs i < j of the bodies x (M, 3) in a box of side L."""
    d = x[:, None] - x[None]
    d -= L * np.round(d / L)
    return np.sqrt((d**2).sum(-1))[np.triu_indices(len(x), 1)]


def contact(path, t0):
    with h5py.File(f"{path}/trajectory.h5", "r") as f:
        U0, L = f.attrs["U0"], f.attrs["L"]
        n = min(f["frames/time"].shape[0], f["frames/q"].shape[0])
        t = f["frames/time"][:n] * U0
        q = f["frames/q"][:n][t >= t0]
    M = q.shape[1]
    edges = np.arange(0.0, R_MAX + DR / 2, DR)
    hist = np.zeros(len(edges) - 1)
    rmin = np.inf
    for x in q:
        r = pair_distances(x, L)
        hist += np.histogram(r, edges)[0]
        rmin = min(rmin, r.min())
    shell = 4 / 3 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    g = hist / (len(q) * M * (M - 1) / 2 * shell / L**3)
    c = 0.5 * (edges[1:] + edges[:-1])
    k = np.argmax(g)
    inside = hist[c < 2.0].sum() / hist.sum() * (M * (M - 1) / 2) / M  # pairs closer than 2R per body
    return c[k], g[k], inside, rmin, len(q)


if __name__ == "__main__":
    t0 = float(sys.argv[1])
    print(f"{'run':<28} {'frames':>6} {'r_peak/R':>8} {'g_peak':>7} {'pairs<2R per body':>18} {'r_min/R':>8}")
    for p in sys.argv[2:]:
        rp, gp, inside, rmin, nf = contact(p, t0)
        print(f"{p:<28} {nf:6d} {rp:8.3f} {gp:7.2f} {inside:18.4f} {rmin:8.3f}")
