"""Drift study: window statistics of sedimentation runs, as CSV and one figure.

For each run folder and each window of W t_s: U_sed/U0, sigma_par, N_Uz (%), the close-pair
density g(2R < r < 2.3R), the smallest centre distance, and the long-wave part of the mean speed

    U_k = (1/N) sum_k f |rho_k|^2 (1 - k_z^2/k^2) / (eta V k^2),   rho_k = sum_i exp(i k.q_i),

over the box modes k = 2 pi n / L with 0 < |n|^2 <= 12 (point Stokeslets in the periodic box,
zero-volume-flux frame; docs/reproduction.md#why-u_sed-drifts).  U_k holds a constant self part;
its changes in time are the changes of the box-scale density fluctuations.

    python studies/drift/windows.py [--n2max N] OUT_STEM WINDOW RUN_DIR[:label] ...
"""

import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from contact import pair_distances
from pyrmb.experiments.static_ensemble import low_mode_oseen_sum

N2_MAX = 12  # box modes k = 2 pi n / L with 0 < |n|^2 <= N2_MAX in U_k
CLOSE = (2.0, 2.3)  # centre distances (units of R) counted as close pairs


def load(path):
    with h5py.File(f"{path}/trajectory.h5", "r") as f:
        n = min(f["frames/time"].shape[0], f["frames/u"].shape[0], f["frames/q"].shape[0])
        a = dict(f.attrs)
        return a, f["frames/time"][:n] * a["U0"], f["frames/u"][:n], f["frames/q"][:n]


def long_wave(q, L, eta, U0, n2_max):
    """U_k/U0 of the long-wave modes per frame.

    U_k/U0 per frame for a unit force per body (scale by the force); q (T, M, 3).  pyrmb.experiments.static_ensemble's
    low_mode_oseen_sum is in units of U_St = 1/(6 pi eta R) (R = 1).
    """
    U_St = 1.0 / (6 * np.pi * eta)
    return np.array([low_mode_oseen_sum(x, L, n2_max) for x in q]) * U_St / U0


def body_force(path, a):
    """The force |F| on one body of the first species.

    |F| on one body of the first species: -rmb_force, times its blob count with
    -rmb_force_per blob.
    """
    F = float(np.linalg.norm(a.get("force", (0.0, 0.0, -a["gravity"]))))
    if "-rmb_force_per blob" in a["options"]:
        with h5py.File(f"{path}/trajectory.h5", "r") as f:
            F *= f[f"shapes/{a['species_names'][0]}/r_ref"].shape[0]
    return F


def windows(path, width):
    a, t, u, q = load(path)
    L, U0, M = a["L"], a["U0"], q.shape[1]
    uz = u[:, :, 2] / U0
    Uk = long_wave(q, L, a["eta"], U0, N2_MAX) * body_force(path, a)
    shell = 4 / 3 * np.pi * (CLOSE[1] ** 3 - CLOSE[0] ** 3) * M * (M - 1) / 2 / L**3
    rows = []
    for lo in np.arange(0.0, t[-1] + 1e-9, width):
        s = np.where((t >= lo) & (t < lo + width))[0]
        if len(s) == 0:
            continue
        U = -uz[s].mean()
        close, dmin = [], []
        for i in s:
            r = pair_distances(q[i], L)
            close.append(np.count_nonzero((r > CLOSE[0]) & (r < CLOSE[1])))
            dmin.append(r.min())
        rows.append(
            (
                lo,
                lo + width,
                U,
                np.sqrt(np.mean((uz[s] + U) ** 2)) / U,
                100 * np.mean(uz[s] > 0),
                np.mean(close) / shell,
                np.min(dmin),
                Uk[s].mean(),
                U - Uk[s].mean(),
            )
        )
    return np.array(rows)


HEADER = "t0,t1,U_sed/U0,sigma_par,N_Uz_percent,g_close,min_distance_R,U_k/U0,(U_sed-U_k)/U0"

if __name__ == "__main__":
    args = sys.argv[1:]
    if args[0] == "--n2max":
        N2_MAX, args = int(args[1]), args[2:]
    stem, width = args[0], float(args[1])
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    for spec in args[2:]:
        path, _, label = spec.partition(":")
        label = label or path
        w = windows(path, width)
        np.savetxt(f"{stem}_{label}.csv", w, delimiter=",", header=HEADER, comments="", fmt="%.5g")
        tc = (w[:, 0] + w[:, 1]) / 2
        (l,) = ax[0].plot(tc, w[:, 2], "o-", label=f"{label}: U_sed")
        ax[0].plot(
            tc,
            w[:, 8] + (w[0, 2] - w[0, 8]),
            "s--",
            color=l.get_color(),
            label=f"{label}: U_sed - U_k (shifted)",
        )
        ax[1].plot(tc, w[:, 7] - w[0, 7], "o-", color=l.get_color(), label=label)
        ax[2].plot(tc, w[:, 4], "o-", color=l.get_color(), label=label)
    ax[0].set(xlabel="t / t_s", ylabel="U_sed / U0", title="(a) mean settling speed")
    ax[1].set(
        xlabel="t / t_s", ylabel="U_k(t) - U_k(0)  [U0]", title=f"(b) long-wave part, modes |n|^2 <= {N2_MAX}"
    )
    ax[2].set(xlabel="t / t_s", ylabel="N_Uz  [%]", title="(c) upward-moving fraction")
    for x in ax:
        x.grid(alpha=0.3)
        x.legend(fontsize=7)
    fig.savefig(f"{stem}.png", dpi=160)
    print("wrote", f"{stem}.png")
