"""Runs of one initial state with different time steps, compared at common times.

For every run (``PATH[:label]``; the first is the reference) and every common frame time t
(units of t_s): the mean settling speed U_sed(t)/U0 = -<u_z>/U0 over the bodies, the fraction
of bodies moving up (N_Uz, per cent), the smallest centre distance (units of R), and the
largest body displacement from the reference at the same time (minimum image, units of R).
Then, per run, the averages over the frames with t >= T0 the relative difference of the
mean U_sed from the reference's, and the reference's N_Uz, over the same frames.

    python studies/timestep/compare.py T0 OUT.csv REF[:label] RUN[:label] ...
"""

import csv
import sys

import h5py
import numpy as np

#: Two frame times are the same when they differ by less than this (units of t_s).
TIME_MATCH = 1e-6


def read_run(path):
    """Frame times (t_s), centres (T, M, 3), velocities (T, M, 3), U0 and L of one run folder."""
    with h5py.File(f"{path}/trajectory.h5", "r") as f:
        U0, L = float(f.attrs["U0"]), float(f.attrs["L"])
        n = min(f["frames/time"].shape[0], f["frames/q"].shape[0], f["frames/u"].shape[0])
        t = f["frames/time"][:n] * U0
        return t, f["frames/q"][:n], f["frames/u"][:n], U0, L


def smallest_distance(x, L):
    """Smallest minimum-image centre distance of the bodies x (M, 3) in a box of side L."""
    d = x[:, None] - x[None]
    d -= L * np.round(d / L)
    r = np.sqrt((d**2).sum(-1))
    return r[np.triu_indices(len(x), 1)].min()


def main(t0, out, specs):
    runs = []
    for s in specs:
        path, _, label = s.partition(":")
        runs.append((label or path, *read_run(path)))
    _, t_ref, q_ref, u_ref, *_ = runs[0]
    rows = []
    print(
        f"{'run':<14} {'frames':>6} {'U_sed/U0':>9} {'rel diff':>9} {'N_Uz %':>7} {'(ref)':>7} {'r_min/R':>8} {'max dq/R':>9}"
    )
    for label, t, q, u, U0, L in runs:
        common = [(i, j) for i, ti in enumerate(t) for j in np.flatnonzero(np.abs(t_ref - ti) < TIME_MATCH)]
        sel = []
        for i, j in common:
            dq = q[i] - q_ref[j]
            dq -= L * np.round(dq / L)
            row = {
                "run": label,
                "t_over_ts": float(t[i]),
                "U_sed_over_U0": float(-u[i, :, 2].mean() / U0),
                "N_Uz_percent": float(100 * (u[i, :, 2] > 0).mean()),
                "r_min_over_R": float(smallest_distance(q[i], L)),
                "max_displacement_from_ref_over_R": float(np.sqrt((dq**2).sum(-1)).max()),
            }
            rows.append(row)
            if t[i] >= t0 - TIME_MATCH:
                sel.append((row, -u_ref[j, :, 2].mean() / U0, 100 * (u_ref[j, :, 2] > 0).mean()))
        U = np.mean([r["U_sed_over_U0"] for r, _, _ in sel])
        U_ref = np.mean([ur for _, ur, _ in sel])
        N_ref = np.mean([nr for _, _, nr in sel])
        sel = [r for r, _, _ in sel]
        print(
            f"{label:<14} {len(sel):6d} {U:9.4f} {(U - U_ref) / U_ref:9.1e} "
            f"{np.mean([r['N_Uz_percent'] for r in sel]):7.2f} {N_ref:7.2f} {min(r['r_min_over_R'] for r in sel):8.3f} "
            f"{max(r['max_displacement_from_ref_over_R'] for r in sel):9.2e}"
        )
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main(float(sys.argv[1]), sys.argv[2], sys.argv[3:])
