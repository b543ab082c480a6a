"""Metropolis Monte Carlo of hard spheres and cubes in a periodic box: HardParticleMC.

Translations uniform in a cube of half-side `step`; for cubes, rotations by left-multiplication
with a rotation about a uniform axis by an angle uniform in [-rot_step, rot_step] (both proposals
symmetric).  A sweep is M trial moves of randomly chosen particles, tested against a cell list;
`adapt` tunes the steps toward TARGET_ACCEPTANCE, `compress` shrinks the box by exact critical
scales (the moves and overlap tests are the kernels of pyrmb.packing.kernels).
"""
import math

import numpy as np

from .. import quaternion
from .geometry import cell_grid, particle_arrays
from .kernels import _any_overlap_cells, _build_cells, _critical_scale, _mc_moves

__all__ = ["HardParticleMC", "TARGET_ACCEPTANCE"]

#: Acceptance ratio the step sizes are adapted toward.
TARGET_ACCEPTANCE = 0.4


class HardParticleMC:
    """Metropolis MC of hard spheres and cubes in a periodic box (state is mutated in place).

    shapes: list of HardShape; species (M,) indices into shapes; q (M, 3); theta (M, 4); L; rng a
    numpy Generator.  The configuration given must be free of overlaps.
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
        self.set_box(q, L)

    @property
    def n(self):
        return len(self.species)

    def set_box(self, q, L):
        """New centres q and box side L (rebuilds the cell list)."""
        self.L = float(L)
        self.q = np.ascontiguousarray(np.mod(q, self.L), dtype=float)
        self.nc, self.cap = cell_grid(self.L, self.circ, self.half, self.n)
        self.members, self.count, self.cell_of = _build_cells(self.q, self.L, self.nc, self.cap)
        if self.count[0] < 0:
            raise RuntimeError("cell overflow: the configuration has overlapping particles")

    def sweeps(self, n_sweeps):
        """n_sweeps * M trial moves with the current step sizes; returns the tally of this call
        [translations tried, accepted, rotations tried, accepted]."""
        before = self.tally.copy()
        chunk = max(1, 20000 // max(self.n, 1))
        done = 0
        while done < n_sweeps:
            k = min(chunk, n_sweeps - done)
            t = k * self.n
            pick = self.rng.integers(0, self.n, size=t)
            u = self.rng.random((t, 5))
            _mc_moves(self.q, self.theta, self.R, self.disp, self.kind, self.half, self.circ,
                      self.L, self.nc, self.members, self.count, self.cell_of, pick, u,
                      self.step, self.rot_step, self.tally)
            done += k
        return self.tally - before

    def adapt(self, n_sweeps, block=5, target=TARGET_ACCEPTANCE):
        """n_sweeps sweeps, rescaling the step sizes every `block` sweeps toward `target`."""
        done = 0
        while done < n_sweeps:
            k = min(block, n_sweeps - done)
            t = self.sweeps(k)
            if t[0]:
                self.step = min(0.5 * self.L, max(1e-6, self.step * _factor(t[1] / t[0], target)))
            if t[2]:
                self.rot_step = min(math.pi, max(1e-6, self.rot_step
                                                 * _factor(t[3] / t[2], target)))
            done += k

    def any_overlap(self, q=None, L=None):
        """Overlap test of the whole configuration via cell lists (q, L default to the state)."""
        q = self.q if q is None else np.ascontiguousarray(np.mod(q, L), dtype=float)
        L = self.L if L is None else float(L)
        nc, cap = cell_grid(L, self.circ, self.half, self.n)
        return _any_overlap_cells(q, self.R, self.kind, self.half, self.circ, L, nc, cap)

    def compress(self, L_target, max_cycles=20000, margin=0.7, window=500, min_progress=1e-4):
        """Shrink the box to L_target: each cycle rescales the centres uniformly by the largest
        factor that keeps the fraction `margin` of the tightest pair's room (the exact critical
        scale of every pair, `_critical_scale`), then runs one adapting MC sweep.  Returns the
        number of sweeps used; RuntimeError if L_target is not reached after max_cycles or if L
        shrank by less than the fraction min_progress over the last `window` cycles (jammed)."""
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
    return min(1.5, max(0.5, acc / target)) if acc > 0 else 0.5

