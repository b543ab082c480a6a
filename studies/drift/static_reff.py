"""Static U_sed/U0 of hard-sphere states packed with contact radius R_eff.

Static U_sed/U0 of MC hard-sphere states of 125 sphere42 (box of phi = 0.1 for R = 1) packed
with contact radius R_eff: one mobility solve per seed (Ewald tolerance 1e-4, rtol 1e-6).

    python studies/drift/static_reff.py R_EFF[,R_EFF...] N_SEEDS [WORK_DIR]
"""

import json
import os
import subprocess
import sys

import numpy as np

from pyrmb.experiments.static_ensemble import low_mode_oseen_sum

M, PHI = 125, 0.1
HERE = os.path.dirname(os.path.abspath(__file__))


def solve(cfg, L):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pyrmb",
            "solve",
            "-rmb_config",
            cfg,
            "-rmb_L",
            repr(L),
            "-rmb_ewald_tol",
            "1e-4",
            "-mob_ksp_rtol",
            "1e-6",
            "-rmb_format",
            "json",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return np.array(json.loads(out.stdout)["U"])


if __name__ == "__main__":
    radii = [float(x) for x in sys.argv[1].split(",")]
    n_seeds = int(sys.argv[2])
    work = sys.argv[3] if len(sys.argv) > 3 else "out/drift/static"
    os.makedirs(work, exist_ok=True)
    L = (M * 4 * np.pi / 3 / PHI) ** (1 / 3)
    # U0: one body alone in the same box
    one = os.path.join(work, "one.txt")
    with open(one, "w") as fh:
        fh.write("sphere42 0 0 0 1 0 0 0\n")
    U0 = -solve(one, L)[0, 2]
    print("R_eff,U_sed/U0,standard_error,seeds,U_k/U0 (modes |n|^2<=3)")
    for r_eff in radii:
        u, uk = [], []
        for seed in range(1, n_seeds + 1):
            cfg = os.path.join(work, f"init_{r_eff}_{seed}.txt")
            if not os.path.exists(cfg):
                subprocess.run(
                    [sys.executable, os.path.join(HERE, "mkinit.py"), str(r_eff), str(seed), cfg],
                    check=True,
                    capture_output=True,
                )
            u.append(-solve(cfg, L)[:, 2].mean() / U0)
            q = np.loadtxt(cfg, usecols=(1, 2, 3))
            uk.append(low_mode_oseen_sum(q, L) * (1.0 / (6 * np.pi)) / U0)  # / U_St -> / U0
        u = np.array(u)
        print(
            f"{r_eff:.4f},{u.mean():.4f},{u.std(ddof=1) / np.sqrt(len(u)):.4f},{len(u)},{np.mean(uk):.4f}",
            flush=True,
        )
