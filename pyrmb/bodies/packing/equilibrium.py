"""Equilibrium hard-particle configurations: equilibrium_configuration and its result, Packing.

Dilute states (phi <= LATTICE_PHI) start from random insertion, dense ones (or a stalled
insertion) from a lattice; above MELT_PHI the lattice is built in a larger box, melted and
compressed to L; then `sweeps` MC sweeps at the target density, the final state checked exactly
for overlaps (see the package docstring of pyrmb.bodies.packing).
"""

import math
from dataclasses import dataclass

import numpy as np

from pyrmb.bodies import quaternion
from pyrmb.bodies.packing.kernels import _overlap_pairs_brute
from pyrmb.bodies.packing.montecarlo import HardParticleMC
from pyrmb.bodies.packing.starts import insertion_state, lattice_state

__all__ = [
    "Packing",
    "PackingError",
    "equilibrium_configuration",
    "PHI_MAX",
    "LATTICE_PHI",
    "MELT_PHI",
    "MELT_SWEEPS",
    "MIN_IMAGE_FACTOR",
]

#: Allowed volume fractions (0, PHI_MAX]; a denser state than MC reaches is a PackingError too.
PHI_MAX = 0.55
#: Above this phi the MC starts from a lattice instead of random insertion.
LATTICE_PHI = 0.3
#: Denser states are reached from a lattice melted at this phi and compressed (an sc lattice of
#: spheres at phi 0.5 stays caged for thousands of sweeps, and aligned cubes above phi 0.3 keep
#: their common orientation); MELT_SWEEPS sweeps melt it before compressing.
MELT_PHI = {"sphere": 0.4, "cube": 0.3}
MELT_SWEEPS = 100
#: The minimum image is exact for overlaps only if L > MIN_IMAGE_FACTOR * (largest circumradius).
MIN_IMAGE_FACTOR = 4.0


@dataclass(frozen=True, eq=False)
class Packing:
    """An equilibrated configuration, the result of :func:`equilibrium_configuration`.

    Parameters
    ----------
    q : ndarray, shape (M, 3)
        Centres in [0, L)^3.
    theta : ndarray, shape (M, 4)
        Unit quaternions (w, x, y, z); uniformly random for spheres.
    species : ndarray of int, shape (M,)
        Indices into `shapes`.
    shapes : tuple of HardShape
    L, phi : float
        Box side and volume fraction.
    seed : int
    start : str
        How the state started: 'insertion', 'sc lattice', 'fcc lattice at phi 0.3 + compression'.
    sweeps, compression_sweeps : int
        MC sweeps at the target density, and spent melting and compressing (0 if none).
    acceptance, rotation_acceptance : float
        Translation acceptance of the frozen-step part; rotation acceptance (nan without cubes).
    step, rot_step : float
        Final translation step (half-side of the proposal cube) and rotation step (rad).
    min_gap : float
        Smallest separation over the pairs (a lower bound for cube pairs).
    rms_displacement : float
        Root-mean-square displacement of the centres over the target-density sweeps.
    """

    q: np.ndarray
    theta: np.ndarray
    species: np.ndarray
    shapes: tuple
    L: float
    phi: float
    seed: int
    start: str  # 'insertion', 'sc lattice', 'fcc lattice at phi 0.3 + compression'
    sweeps: int  # MC sweeps at the target density
    compression_sweeps: int  # MC sweeps spent melting and compressing (0 if none)
    acceptance: float  # translation acceptance, frozen-step part
    rotation_acceptance: float  # rotation acceptance (nan without cubes)
    step: float  # final translation step (half-side of the proposal cube)
    rot_step: float  # final rotation step (rad)
    min_gap: float  # min over pairs of the separation (a lower bound for cube pairs)
    rms_displacement: float  # rms displacement of the centres over the target-density sweeps

    @property
    def n(self):
        """Number of particles M."""
        return len(self.q)

    def summary(self):
        """One line describing the state and how it was reached."""
        rot = (
            ""
            if math.isnan(self.rotation_acceptance)
            else f", rotation acceptance {self.rotation_acceptance:.2f} (step {self.rot_step:.3g} rad)"
        )
        return (
            f"{self.n} bodies, phi = {self.phi:.4f}, L = {self.L:.4f}, start: {self.start}, "
            f"{self.sweeps} sweeps (+{self.compression_sweeps} compressing), translation "
            f"acceptance {self.acceptance:.2f} (step {self.step:.3g}){rot}, min gap "
            f"{self.min_gap:.3g}, rms displacement {self.rms_displacement:.3g}, no overlaps"
        )


def _describe(shapes, counts):
    """The mixture in words, e.g. ``'10 spheres + 5 cubes'``."""
    return " + ".join(f"{c} {s.kind}s" for s, c in zip(shapes, counts) if c)


class PackingError(ValueError):
    """A state the Monte Carlo cannot make, with the volume fraction it was asked for.

    ``str(exc)`` reads ``"<phi>: <reason>"``; the option layer puts the flag that set phi in
    front of it.

    Parameters
    ----------
    phi : float
        The volume fraction asked for.
    reason : str
        Why the state cannot be made.
    """

    def __init__(self, phi, reason):
        super().__init__(f"{phi:.4g}: {reason}")
        self.phi, self.reason = phi, reason


def equilibrium_configuration(shapes, counts, L, seed, sweeps=300, max_compression_sweeps=20000):
    """Equilibrium configuration of hard particles in a periodic box.

    Parameters
    ----------
    shapes : sequence of HardShape
    counts : sequence of int
        Particles of each shape (same length, >= 0, sum >= 1).
    L : float
        Box side, in units of R.
    seed : int
        Seed of the random generator.
    sweeps : int
        MC sweeps at the target density (half adapting the steps, half with frozen steps).
    max_compression_sweeps : int
        Budget of the compression of dense states (see :meth:`HardParticleMC.compress`).

    Returns
    -------
    Packing

    Raises
    ------
    PackingError
        If phi is outside (0, PHI_MAX], if the box is too small for the minimum image, or if the
        MC cannot reach the state.
    ValueError
        For inconsistent shapes and counts.
    """
    shapes = tuple(shapes)
    counts = [int(c) for c in counts]
    if len(shapes) != len(counts) or any(c < 0 for c in counts) or sum(counts) < 1:
        raise ValueError("shapes and counts must have the same length, counts >= 0, sum >= 1")
    L = float(L)
    vol = sum(c * s.volume for s, c in zip(shapes, counts))
    phi = vol / L**3 if L > 0 else math.inf
    what = _describe(shapes, counts)
    if not (0.0 < phi <= PHI_MAX * (1 + 1e-9)):
        raise PackingError(phi, f"volume fraction of {what} outside the allowed range (0, {PHI_MAX}]")
    circ_max = max(s.circumradius for s, c in zip(shapes, counts) if c)
    M = sum(counts)
    if L <= MIN_IMAGE_FACTOR * circ_max:
        raise PackingError(
            phi,
            f"box side L = {L:.4g} for {what} is too small (the minimum image "
            f"needs L > {MIN_IMAGE_FACTOR:g} x circumradius = "
            f"{MIN_IMAGE_FACTOR * circ_max:.4g}); use more bodies or a lower phi",
        )
    rng = np.random.default_rng(seed)
    species = rng.permutation(np.repeat(np.arange(len(shapes)), counts))
    has_cubes = any(shapes[s].kind == "cube" for s in set(species.tolist()))

    state = None
    start = "insertion"
    if phi <= LATTICE_PHI * (1 + 1e-9):
        state = insertion_state(shapes, species, L, rng)
    L0 = L
    if state is None:
        phi0 = min([phi] + [MELT_PHI[s.kind] for s, c in zip(shapes, counts) if c])
        L_melt = L * (phi / phi0) ** (1.0 / 3.0) if phi0 < phi * (1 - 1e-9) else L
        q0, theta0, grow, lattice = lattice_state(shapes, species, L_melt, rng)
        L0 = L_melt * grow
        start = f"{lattice} lattice" + (f" at phi {vol / L0**3:.3g} + compression" if L0 > L else "")
    else:
        q0, theta0 = state
    mc = HardParticleMC(shapes, species, q0, theta0, L0, rng)
    mc.step = 0.2 * min(s.inradius for s in shapes)
    compression = 0
    if L0 > L:
        mc.adapt(MELT_SWEEPS)
        compression = MELT_SWEEPS
        try:
            compression += mc.compress(L, max_cycles=max_compression_sweeps)
        except RuntimeError:
            phi_got = vol / mc.L**3
            raise PackingError(
                phi, f"beyond what MC reaches for {what} (compression stalled at phi = {phi_got:.4g})"
            ) from None
    n_adapt = sweeps // 2
    mc.disp[:] = 0.0
    mc.adapt(n_adapt)
    t = mc.sweeps(sweeps - n_adapt)
    pairs, gmin = _overlap_pairs_brute(mc.q, mc.R, mc.kind, mc.half, mc.circ, mc.L)
    if len(pairs):
        raise RuntimeError(f"MC produced {len(pairs)} overlapping pairs, e.g. {pairs[0]}")
    theta = quaternion.normalise(mc.theta)
    acc = t[1] / t[0] if t[0] else math.nan
    racc = t[3] / t[2] if (has_cubes and t[2]) else math.nan
    rms = float(np.sqrt(np.mean(np.sum(mc.disp**2, axis=1))))
    return Packing(
        q=mc.q.copy(),
        theta=theta,
        species=species.copy(),
        shapes=shapes,
        L=L,
        phi=phi,
        seed=int(seed),
        start=start,
        sweeps=int(sweeps),
        compression_sweeps=int(compression),
        acceptance=float(acc),
        rotation_acceptance=float(racc),
        step=mc.step,
        rot_step=mc.rot_step,
        min_gap=float(gmin) if M > 1 else math.inf,
        rms_displacement=rms,
    )
