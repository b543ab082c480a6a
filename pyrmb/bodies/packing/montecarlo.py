"""Metropolis Monte Carlo of hard spheres and cubes in a periodic box: HardParticleMC.

Translations uniform in a cube of half-side `step`; for cubes, rotations by left-multiplication
with a rotation about a uniform axis by an angle uniform in [-rot_step, rot_step] (both proposals
symmetric).  A sweep is M trial moves of randomly chosen particles, tested against a cell list;
`adapt` tunes the steps toward TARGET_ACCEPTANCE, `compress` shrinks the box by exact critical
scales (the moves and overlap tests are the kernels of pyrmb.bodies.packing.kernels).
"""

import logging
import math
import time

import numpy as np

from pyrmb.bodies import quaternion
from pyrmb.log import PROGRESS, SLOW_STAGE_SECONDS
from pyrmb.bodies.packing.geometry import cell_grid, particle_arrays
from pyrmb.bodies.packing.kernels import _any_overlap_cells, _build_cells, _critical_scale, _mc_moves

__all__ = ["HardParticleMC", "TARGET_ACCEPTANCE"]

_log = logging.getLogger(__name__)

#: Acceptance ratio the step sizes are adapted toward.
TARGET_ACCEPTANCE = 0.4


class HardParticleMC:
    """Metropolis MC of hard spheres and cubes in a periodic box (the state is mutated in place).

    Parameters
    ----------
    shapes : sequence of HardShape
    species : array_like of int, shape (M,)
        Indices into `shapes`.
    q : array_like, shape (M, 3)
        Centres, free of overlaps.
    theta : array_like, shape (M, 4)
        Unit quaternions.
    L : float
        Box side.
    rng : numpy.random.Generator
    step : float
        Translation step (half-side of the proposal cube).
    rot_step : float
        Largest rotation angle of a proposal (rad).
    """

    def __init__(self, shapes, species, q, theta, L, rng, step=0.2, rot_step=0.2):
        self.shapes = tuple(shapes)
        self.species = np.asarray(species, dtype=np.int64)
        self.kind, self.half, self.circ = particle_arrays(self.shapes, self.species)
        self.rng = rng
        self.step = float(step)
        self.rot_step = float(rot_step)
        self.theta = np.ascontiguousarray(theta, dtype=float)
        self.R = np.ascontiguousarray(quaternion.rotation_matrix(self.theta))
        self.disp = np.zeros((len(self.species), 3))
        self.tally = np.zeros(4, dtype=np.int64)
        self.swept = 0  # sweeps run, for the progress lines
        self._line_at = time.time()
        self.set_box(q, L)

    @property
    def n(self):
        """Number of particles M."""
        return len(self.species)

    def set_box(self, q, L):
        """Set new centres and box side (rebuilds the cell list).

        Parameters
        ----------
        q : array_like, shape (M, 3)
            Centres (wrapped into the box).
        L : float
            Box side.

        Raises
        ------
        RuntimeError
            If a cell overflows (the configuration has overlapping particles).
        """
        self.L = float(L)
        self.q = np.ascontiguousarray(np.mod(q, self.L), dtype=float)
        self.nc, self.cap = cell_grid(self.L, self.circ, self.half, self.n)
        self.members, self.count, self.cell_of = _build_cells(self.q, self.L, self.nc, self.cap)
        if self.count[0] < 0:
            raise RuntimeError("cell overflow: the configuration has overlapping particles")

    def sweeps(self, n_sweeps):
        """Run sweeps of M trial moves each with the current step sizes.

        Parameters
        ----------
        n_sweeps : int

        Returns
        -------
        ndarray of int64, shape (4,)
            Tally of this call: translations tried, accepted, rotations tried, accepted.
        """
        before = self.tally.copy()
        chunk = max(1, 20000 // max(self.n, 1))
        done = 0
        while done < n_sweeps:
            k = min(chunk, n_sweeps - done)
            t = k * self.n
            pick = self.rng.integers(0, self.n, size=t)
            u = self.rng.random((t, 5))
            _mc_moves(
                self.q,
                self.theta,
                self.R,
                self.disp,
                self.kind,
                self.half,
                self.circ,
                self.L,
                self.nc,
                self.members,
                self.count,
                self.cell_of,
                pick,
                u,
                self.step,
                self.rot_step,
                self.tally,
            )
            done += k
            self.swept += k
            if _log.isEnabledFor(PROGRESS) and time.time() - self._line_at >= SLOW_STAGE_SECONDS:
                self._line_at = time.time()
                _log.log(PROGRESS, f"# set-up: Monte Carlo: {self.swept} sweeps of {self.n} bodies done")
        return self.tally - before

    def adapt(self, n_sweeps, block=5, target=TARGET_ACCEPTANCE):
        """Run sweeps, rescaling the step sizes toward a target acceptance.

        Parameters
        ----------
        n_sweeps : int
        block : int
            Sweeps between rescalings.
        target : float
            Target acceptance ratio.
        """
        done = 0
        while done < n_sweeps:
            k = min(block, n_sweeps - done)
            t = self.sweeps(k)
            if t[0]:
                self.step = min(0.5 * self.L, max(1e-6, self.step * _factor(t[1] / t[0], target)))
            if t[2]:
                self.rot_step = min(math.pi, max(1e-6, self.rot_step * _factor(t[3] / t[2], target)))
            done += k

    def any_overlap(self, q=None, L=None):
        """Overlap test of the whole configuration with cell lists.

        Parameters
        ----------
        q : array_like, shape (M, 3), optional
            Centres (default: the state's).
        L : float, optional
            Box side (default: the state's).

        Returns
        -------
        bool
        """
        q = self.q if q is None else np.ascontiguousarray(np.mod(q, L), dtype=float)
        L = self.L if L is None else float(L)
        nc, cap = cell_grid(L, self.circ, self.half, self.n)
        return _any_overlap_cells(q, self.R, self.kind, self.half, self.circ, L, nc, cap)

    def compress(self, L_target, max_cycles=20000, margin=0.7, window=500, min_progress=1e-4):
        """Shrink the box to a target side.

        Each cycle rescales the centres uniformly by the largest factor that keeps the fraction
        `margin` of the tightest pair's room (the exact critical scale of every pair), then runs one
        adapting MC sweep.

        Parameters
        ----------
        L_target : float
            Target box side.
        max_cycles : int
            Largest number of cycles.
        margin : float
            Fraction of the critical scale used per cycle.
        window, min_progress : int, float
            Jammed if L shrank by less than the fraction `min_progress` over the last `window` cycles.

        Returns
        -------
        int
            Sweeps used.

        Raises
        ------
        RuntimeError
            If L_target is not reached after `max_cycles` cycles, or the state jammed.
        """
        used = 0
        history = []
        for _ in range(max_cycles):
            history.append(self.L)
            if len(history) > window and history[-window - 1] - self.L < min_progress * self.L:
                break
            s_t = L_target / self.L
            if s_t >= 1.0:
                return used
            s_c = _critical_scale(self.q, self.R, self.kind, self.half, self.circ, self.L, s_t)
            if s_c < s_t:
                self.set_box(self.q * s_t, L_target)
                return used
            s = 1.0 - margin * (1.0 - s_c)
            if s < 1.0:
                self.set_box(self.q * s, self.L * s)
            self.adapt(1, block=1)
            used += 1
        raise RuntimeError(f"compression stalled at L = {self.L:.6g} (target {L_target:.6g})")


def _factor(acc, target):
    """Step rescaling factor from an acceptance ratio, clipped to [0.5, 1.5]."""
    return min(1.5, max(0.5, acc / target)) if acc > 0 else 0.5
