"""Synthetic trajectories with known statistics (tests, benchmarks, demos of the analysis).

Positions are either an ideal gas (uniform, independent every frame) or a fixed simple cubic
lattice; velocities are Gaussian: the settling speed w = -u_z has mean ``mean[s]`` (times
``1 + transient_amp exp(-t/transient_tau)``) and spread ``sd_par[s]``, each horizontal component
spread ``sd_perp[s]``, independently per body and frame.  The expected observables are then
U_sed/U0 = mean/U0, sigma_par = sd_par/mean, sigma_perp = sqrt(2) sd_perp/mean, N_Uz =
100 Phi(-mean/sd_par).

``python -m pyrmb.analysis.synthetic DIR [M T]`` writes one run (used for the timing benchmark).
"""

from __future__ import annotations

import sys
import time as _time
from pathlib import Path

import numpy as np

from pyrmb.io import TRAJECTORY_NAME, TrajectoryWriter

__all__ = ["toy_shape", "synthetic_attrs", "write_synthetic_run", "lattice_positions"]

SPHERE_VOLUME = 4.0 * np.pi / 3.0


def toy_shape(name="sphere42", a=0.2435531, U0=1.0, U_St=1.2):
    """A species record for TrajectoryWriter: an octahedron of 6 blobs as r_ref.

    Parameters
    ----------
    name : str
    a : float
        Blob radius, in units of R.
    U0, U_St : float
        The species' reference speeds.

    Returns
    -------
    dict
    """
    r = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    return {"name": name, "a": a, "volume": SPHERE_VOLUME, "U0": U0, "U_St": U_St, "r_ref": 0.89 * r}


def synthetic_attrs(M, L, phi=None, case=None, U0=1.0, dt=0.1, seed=0, shapes_label=None):
    """Root attributes of a synthetic run.

    Parameters
    ----------
    M : int
        Number of bodies.
    L : float
        Box side (0: free space).
    phi : float, optional
        Default M V_sphere / L^3.
    case : str, optional
        Default from `shapes_label`, phi and L.
    U0, dt : float
    seed : int
    shapes_label : str, optional
        Default ``sphere42:M``.

    Returns
    -------
    dict
    """
    shapes_label = shapes_label or f"sphere42:{M}"
    phi = M * SPHERE_VOLUME / L**3 if phi is None and L > 0 else (phi or 0.0)
    case = case or f"{shapes_label} phi={phi:.4g} L={L:.4g}"
    return {
        "code_version": "synthetic",
        "n_ranks": 1,
        "L": float(L),
        "phi": float(phi),
        "eta": 1.0,
        "gravity": 1.0,
        "U0": float(U0),
        "U_St": float(U0) * 1.2,
        "options": "-synthetic",
        "seed": int(seed),
        "dt": float(dt),
        "ts_type": "rk",
        "mobility": "periodic" if L > 0 else "free",
        "case": case,
    }


def lattice_positions(n, spacing):
    """Centres of a simple cubic lattice of n^3 sites with the given spacing, offset by spacing/2.

    Returns
    -------
    ndarray, shape (n**3, 3)
    """
    g = np.arange(n) * spacing + 0.5 * spacing
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def write_synthetic_run(
    folder,
    M=27,
    T=200,
    L=12.0,
    mean=1.0,
    sd_par=0.3,
    sd_perp=0.2,
    dt=0.1,
    seed=0,
    U0=1.0,
    species=None,
    shapes=None,
    positions="uniform",
    transient_amp=0.0,
    transient_tau=1.0,
    case=None,
    phi=None,
    block=2000,
) -> Path:
    """Write ``folder/trajectory.h5`` with the statistics described in the module docstring.

    Parameters
    ----------
    folder : str or os.PathLike
    M, T : int
        Bodies and frames.
    L : float
        Box side.
    mean, sd_par, sd_perp : float or sequence of float
        Mean settling speed and spreads, per species if sequences.
    dt : float
        Time between frames.
    seed : int
    U0 : float
    species : array_like of int, shape (M,), optional
        Default all zeros.
    shapes : list of dict, optional
        Species records (see :func:`toy_shape`).
    positions : {'uniform', 'lattice'} or array_like, shape (M, 3)
        Ideal gas, a lattice (M must be a cube, spacing L/n), or fixed positions.
    transient_amp, transient_tau : float
        The mean speed is multiplied by 1 + transient_amp exp(-t / transient_tau).
    case, phi : optional
        As for :func:`synthetic_attrs`.
    block : int
        Frames written per call of the writer.

    Returns
    -------
    pathlib.Path
        The trajectory file.
    """
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    species = np.zeros(M, dtype=np.int64) if species is None else np.asarray(species)
    if shapes is None:
        shapes = (
            [toy_shape("sphere42", U0=U0)]
            if species.max() == 0
            else [
                toy_shape(n, U0=U0) for n in ("sphere42", "cube125", "third", "fourth")[: species.max() + 1]
            ]
        )
    mean_b = np.broadcast_to(np.asarray(mean, float), (len(shapes),))[species]
    spar_b = np.broadcast_to(np.asarray(sd_par, float), (len(shapes),))[species]
    sperp_b = np.broadcast_to(np.asarray(sd_perp, float), (len(shapes),))[species]
    label = "+".join(f"{s['name']}:{int(np.sum(species == i))}" for i, s in enumerate(shapes))
    attrs = synthetic_attrs(M, L, phi=phi, case=case, U0=U0, dt=dt, seed=seed, shapes_label=label)
    fixed = None
    if isinstance(positions, str) and positions == "lattice":
        n = round(M ** (1 / 3))
        if n**3 != M:
            raise ValueError("lattice positions need M = n^3")
        fixed = lattice_positions(n, L / n)
    elif not isinstance(positions, str):
        fixed = np.asarray(positions, dtype=float).reshape(M, 3)
    w = TrajectoryWriter(folder / TRAJECTORY_NAME, attrs, shapes, species)
    try:
        theta = np.zeros((1, M, 4))
        theta[..., 0] = 1.0
        for a in range(0, T, block):
            b = min(T, a + block)
            nb = b - a
            steps = np.arange(a, b)
            t = steps * dt
            amp = 1.0 + transient_amp * np.exp(-t / transient_tau)
            uz = -(mean_b[None, :] * amp[:, None] + spar_b[None, :] * rng.standard_normal((nb, M)))
            uxy = sperp_b[None, :, None] * rng.standard_normal((nb, M, 2))
            u = np.concatenate([uxy, uz[..., None]], axis=2)
            if fixed is not None:
                q = np.broadcast_to(fixed, (nb, M, 3))
            else:
                q = rng.uniform(0.0, L if L > 0 else 10.0, size=(nb, M, 3))
            omega = 0.01 * rng.standard_normal((nb, M, 3))
            w.extend(
                steps,
                t,
                q,
                np.broadcast_to(theta, (nb, M, 4)),
                u,
                omega,
                np.full(nb, 5, dtype=np.int32),
                np.full(nb, 1e-7),
            )
    finally:
        w.close()
    return folder / TRAJECTORY_NAME


if __name__ == "__main__":  # pragma: no cover - benchmark helper
    out = Path(sys.argv[1])
    M = int(sys.argv[2]) if len(sys.argv) > 2 else 125
    T = int(sys.argv[3]) if len(sys.argv) > 3 else 100_000
    t0 = _time.perf_counter()
    L = (M * SPHERE_VOLUME / 0.1) ** (1 / 3)
    write_synthetic_run(out, M=M, T=T, L=L, transient_amp=0.5, transient_tau=50.0, block=5000)
    print(f"wrote {out / TRAJECTORY_NAME}: M={M} T={T} in {_time.perf_counter() - t0:.1f} s")
