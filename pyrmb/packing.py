"""Equilibrium hard-particle configurations by Metropolis Monte Carlo (DESIGN section 7).

Hard spheres (radius R), hard cubes (side h, any orientation) and mixtures of them in a periodic
cube of side L, minimum image.  A generic body is packed as the hard sphere of a given radius.

    shapes = [HardShape.sphere(), HardShape.cube()]
    L = box_side(shapes, [75, 75], phi=0.3)
    p = equilibrium_configuration(shapes, [75, 75], L, seed=3)
    p.q, p.theta, p.species, p.acceptance, p.min_gap

How a state is reached:
- dilute (phi <= LATTICE_PHI): random sequential insertion (random centre and orientation), then MC;
- dense, or when insertion stalls: a simple cubic, bcc or fcc lattice (the one needing the least
  room) filled to the count, the species shuffled over randomly chosen sites; cubes get random
  orientations where they fit and stay aligned elsewhere.  Above MELT_PHI (0.4 for spheres, 0.3
  with cubes), or if the lattice does not fit, it is built in a larger box, melted by MELT_SWEEPS
  sweeps and compressed: one MC sweep alternates with a uniform rescaling of the centres by 70 %
  of the largest overlap-free step (the exact critical scale of every pair: for two cubes of fixed
  orientation min over the 15 axes of r_n / |d.n|), until the box has side L;
- then `sweeps` MC sweeps at the target density: translations (uniform in a cube of half-side
  `step`) and, for cubes, rotations (left-multiplication by a rotation about a uniform axis by an
  angle uniform in [-rot_step, rot_step]); both proposals are symmetric.  During the first half of
  the sweeps the step sizes are adapted toward TARGET_ACCEPTANCE, then frozen; the reported
  acceptance ratios are those of the frozen second half.
A sweep is M trial moves of randomly chosen particles.  Overlap tests use a cell list (cells no
smaller than the largest pair of circumradii) updated on each accepted move; cube-cube pairs use
the separating-axis test of two oriented boxes (15 axes), sphere-cube pairs the closest point of
the cube.  Every random number comes from numpy's Generator seeded with `seed`, so a seed fixes the
configuration.  The final state passes an exact all-pairs overlap check (`overlaps`), else
RuntimeError.
"""
import math
from dataclasses import dataclass

import numba
import numpy as np

from . import quaternion
from .errors import UserError

__all__ = ["HardShape", "Packing", "HardParticleMC", "equilibrium_configuration", "overlaps",
           "overlap_depths",
           "box_side", "CUBE_SIDE", "PHI_MAX", "MIN_IMAGE_FACTOR"]

CUBE_SIDE = (4.0 * math.pi / 3.0) ** (1.0 / 3.0)
#: Allowed volume fractions (0, PHI_MAX]; a denser state than MC reaches is also a UserError.
PHI_MAX = 0.55
#: Above this phi the MC starts from a lattice instead of random insertion.
LATTICE_PHI = 0.3
#: Denser states are reached from a lattice melted at this phi and compressed (an sc lattice of
#: spheres at phi 0.5 stays caged for thousands of sweeps, and aligned cubes above phi 0.3 keep
#: their common orientation); MELT_SWEEPS sweeps melt it before compressing.
MELT_PHI = {"sphere": 0.4, "cube": 0.3}
MELT_SWEEPS = 100
TARGET_ACCEPTANCE = 0.4
#: The minimum image is exact for overlaps only if L > MIN_IMAGE_FACTOR * (largest circumradius).
MIN_IMAGE_FACTOR = 4.0
_SPHERE, _CUBE = 0, 1
_KINDS = {"sphere": _SPHERE, "cube": _CUBE}
_EPS = 1e-12            # added to |R_ij| in the separating-axis test (parallel edges)


@dataclass(frozen=True)
class HardShape:
    """A hard particle: kind 'sphere' (size = radius) or 'cube' (size = side)."""
    kind: str
    size: float

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"HardShape kind {self.kind!r}: expected one of {sorted(_KINDS)}")
        if not (self.size > 0 and math.isfinite(self.size)):
            raise ValueError(f"HardShape size must be positive, got {self.size}")

    @classmethod
    def sphere(cls, radius=1.0):
        return cls("sphere", float(radius))

    @classmethod
    def cube(cls, side=CUBE_SIDE):
        return cls("cube", float(side))

    @property
    def volume(self):
        return 4.0 * math.pi / 3.0 * self.size ** 3 if self.kind == "sphere" else self.size ** 3

    @property
    def circumradius(self):
        return self.size if self.kind == "sphere" else 0.5 * math.sqrt(3.0) * self.size

    @property
    def inradius(self):
        return self.size if self.kind == "sphere" else 0.5 * self.size

    @property
    def half(self):
        """Radius for spheres, half-side for cubes (the kernels' size parameter)."""
        return self.size if self.kind == "sphere" else 0.5 * self.size


@dataclass(frozen=True, eq=False)
class Packing:
    """An equilibrated configuration.  q (M, 3) in [0, L)^3, theta (M, 4) unit (w, x, y, z)
    (uniformly random for spheres), species (M,) indices into `shapes`."""
    q: np.ndarray
    theta: np.ndarray
    species: np.ndarray
    shapes: tuple
    L: float
    phi: float
    seed: int
    start: str                    # 'insertion', 'sc lattice', 'fcc lattice at phi 0.3 + compression'
    sweeps: int                   # MC sweeps at the target density
    compression_sweeps: int       # MC sweeps spent melting and compressing (0 if none)
    acceptance: float             # translation acceptance, frozen-step part
    rotation_acceptance: float    # rotation acceptance (nan without cubes)
    step: float                   # final translation step (half-side of the proposal cube)
    rot_step: float               # final rotation step (rad)
    min_gap: float                # min over pairs of the separation (a lower bound for cube pairs)
    rms_displacement: float       # rms displacement of the centres over the target-density sweeps

    @property
    def n(self):
        return len(self.q)

    def summary(self):
        rot = "" if math.isnan(self.rotation_acceptance) else \
            f", rotation acceptance {self.rotation_acceptance:.2f} (step {self.rot_step:.3g} rad)"
        return (f"{self.n} bodies, phi = {self.phi:.4f}, L = {self.L:.4f}, start: {self.start}, "
                f"{self.sweeps} sweeps (+{self.compression_sweeps} compressing), translation "
                f"acceptance {self.acceptance:.2f} (step {self.step:.3g}){rot}, min gap "
                f"{self.min_gap:.3g}, rms displacement {self.rms_displacement:.3g}, no overlaps")


def box_side(shapes, counts, phi):
    """L with sum(counts * V) / L^3 = phi."""
    vol = sum(c * s.volume for s, c in zip(shapes, counts))
    return (vol / phi) ** (1.0 / 3.0)


# ------------------------------------------------------------------ numba geometry kernels


@numba.njit(cache=True)
def _rot_from_quat(t, R):
    w, x, y, z = t[0], t[1], t[2], t[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(cache=True)
def _sat_separation(d, R, ia, ib, ea, eb, C, Ca, t):
    """Separating-axis test of two cubes (half-sides ea, eb, rotation matrices A = R[ia],
    B = R[ib] whose columns are the body axes, centre offset d = c_B - c_A).  Returns the largest
    separation of the projections over the 15 axes, normalised by the axis length: > 0 means
    disjoint (and is a lower bound of the distance), <= 0 means overlapping.  C, Ca (3, 3) and
    t (3) are work arrays."""
    for k in range(3):
        t[k] = R[ia, 0, k] * d[0] + R[ia, 1, k] * d[1] + R[ia, 2, k] * d[2]
        for m in range(3):
            C[k, m] = (R[ia, 0, k] * R[ib, 0, m] + R[ia, 1, k] * R[ib, 1, m]
                       + R[ia, 2, k] * R[ib, 2, m])
            Ca[k, m] = abs(C[k, m]) + _EPS
    best = -1e300
    for k in range(3):                                       # faces of A
        s = abs(t[k]) - (ea + eb * (Ca[k, 0] + Ca[k, 1] + Ca[k, 2]))
        best = max(best, s)
    for m in range(3):                                       # faces of B
        tb = t[0] * C[0, m] + t[1] * C[1, m] + t[2] * C[2, m]
        s = abs(tb) - (ea * (Ca[0, m] + Ca[1, m] + Ca[2, m]) + eb)
        best = max(best, s)
    for i in range(3):                                       # edge x edge
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            ra = ea * (Ca[i2, j] + Ca[i1, j])
            rb = eb * (Ca[i, j2] + Ca[i, j1])
            s = abs(t[i2] * C[i1, j] - t[i1] * C[i2, j]) - (ra + rb)
            norm2 = 1.0 - C[i, j] * C[i, j]
            if norm2 > 1e-12:          # parallel edges: covered by the face axes
                best = max(best, s / math.sqrt(norm2))
    return best


@numba.njit(cache=True)
def _sphere_cube_gap(d, R, ib, r, e):
    """Distance from a sphere (radius r) to a cube (half-side e, axes R[ib]) minus r, where d is the
    sphere centre minus the cube centre (negative: overlap; inside the cube: -r - depth)."""
    dist2 = 0.0
    inside = 1e300
    for m in range(3):
        x = R[ib, 0, m] * d[0] + R[ib, 1, m] * d[1] + R[ib, 2, m] * d[2]
        ax = abs(x)
        if ax > e:
            dist2 += (ax - e) ** 2
        inside = min(inside, e - ax)
    if dist2 > 0:
        return math.sqrt(dist2) - r
    return -r - inside


@numba.njit(cache=True)
def _work():
    """Work arrays of _pair_gap: d (3), t (3), C (3, 3), Ca (3, 3)."""
    return np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))


@numba.njit(cache=True)
def _pair_gap(i, j, q, R, kind, half, circ, L, exact, d, t, C, Ca):
    """Separation of particles i and j (minimum image): > 0 disjoint, <= 0 overlapping.  Pairs
    farther apart than the sum of circumradii return the centre-distance bound unless `exact`.
    d, t, C, Ca are work arrays (from _work)."""
    dx = q[j, 0] - q[i, 0]
    dy = q[j, 1] - q[i, 1]
    dz = q[j, 2] - q[i, 2]
    dx -= L * math.floor(dx / L + 0.5)
    dy -= L * math.floor(dy / L + 0.5)
    dz -= L * math.floor(dz / L + 0.5)
    r2 = dx * dx + dy * dy + dz * dz
    reach = circ[i] + circ[j]
    if r2 >= reach * reach and not exact:
        return 1.0
    rr = math.sqrt(r2)
    ki = kind[i]
    kj = kind[j]
    if ki == _SPHERE and kj == _SPHERE:
        return rr - half[i] - half[j]
    d[0] = dx
    d[1] = dy
    d[2] = dz
    if ki == _CUBE and kj == _CUBE:
        return _sat_separation(d, R, i, j, half[i], half[j], C, Ca, t)
    if ki == _SPHERE:                   # d = c_cube - c_sphere
        for k in range(3):
            d[k] = -d[k]
        return _sphere_cube_gap(d, R, j, half[i], half[j])
    return _sphere_cube_gap(d, R, i, half[j], half[i])


@numba.njit(cache=True)
def _overlap_pairs_brute(q, R, kind, half, circ, L):
    """All overlapping pairs (i, j, gap) by an all-pairs loop (the final exact check), and the min
    gap."""
    n = q.shape[0]
    out = []
    gmin = 1e300
    d, t, C, Ca = _work()
    for i in range(n):
        for j in range(i + 1, n):
            g = _pair_gap(i, j, q, R, kind, half, circ, L, True, d, t, C, Ca)
            if g <= 0.0:
                out.append((i, j, g))
            gmin = min(gmin, g)
    return out, gmin


@numba.njit(cache=True)
def _sphere_cube_critical(d, R, ib, r, e):
    """Largest s with the sphere at s d (relative to the cube centre) overlapping the cube."""
    lo = 0.0
    nd = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    hi = (math.sqrt(3.0) * e + r) / nd
    p = np.empty(3)
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        for k in range(3):
            p[k] = mid * d[k]
        if _sphere_cube_gap(p, R, ib, r, e) <= 0.0:
            lo = mid
        else:
            hi = mid
    return hi


@numba.njit(cache=True)
def _cube_cube_critical(d, R, ia, ib, ea, eb, C, Ca, t):
    """Largest s with cubes at centre offset s d overlapping, orientations fixed: along each of
    the 15 axes n the projections separate iff s |d.n| > r_n, so it is min_n r_n / |d.n|."""
    for k in range(3):
        t[k] = R[ia, 0, k] * d[0] + R[ia, 1, k] * d[1] + R[ia, 2, k] * d[2]
        for m in range(3):
            C[k, m] = (R[ia, 0, k] * R[ib, 0, m] + R[ia, 1, k] * R[ib, 1, m]
                       + R[ia, 2, k] * R[ib, 2, m])
            Ca[k, m] = abs(C[k, m]) + _EPS
    best = 1e300
    for k in range(3):
        p = abs(t[k])
        if p > 0:
            best = min(best, (ea + eb * (Ca[k, 0] + Ca[k, 1] + Ca[k, 2])) / p)
    for m in range(3):
        p = abs(t[0] * C[0, m] + t[1] * C[1, m] + t[2] * C[2, m])
        if p > 0:
            best = min(best, (ea * (Ca[0, m] + Ca[1, m] + Ca[2, m]) + eb) / p)
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            if 1.0 - C[i, j] * C[i, j] <= 1e-12:
                continue
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            p = abs(t[i2] * C[i1, j] - t[i1] * C[i2, j])
            if p > 0:
                r = ea * (Ca[i2, j] + Ca[i1, j]) + eb * (Ca[i, j2] + Ca[i, j1])
                best = min(best, r / p)
    return best


@numba.njit(cache=True)
def _critical_scale(q, R, kind, half, circ, L, s_min):
    """Largest factor s >= s_min at which rescaling all centres (and L) by s makes some pair
    overlap (all pairs, orientations fixed); s_min if no pair overlaps down to s_min."""
    n = q.shape[0]
    d = np.empty(3)
    t = np.empty(3)
    C = np.empty((3, 3))
    Ca = np.empty((3, 3))
    worst = s_min
    for i in range(n):
        for j in range(i + 1, n):
            r2 = 0.0
            for k in range(3):
                x = q[j, k] - q[i, k]
                x -= L * np.rint(x / L)
                d[k] = x
                r2 += x * x
            rr = math.sqrt(r2)
            if rr * s_min >= circ[i] + circ[j]:
                continue
            if kind[i] == _SPHERE and kind[j] == _SPHERE:
                sc = (half[i] + half[j]) / rr
            elif kind[i] == _CUBE and kind[j] == _CUBE:
                sc = _cube_cube_critical(d, R, i, j, half[i], half[j], C, Ca, t)
            elif kind[i] == _SPHERE:
                for k in range(3):
                    d[k] = -d[k]
                sc = _sphere_cube_critical(d, R, j, half[i], half[j])
            else:
                sc = _sphere_cube_critical(d, R, i, half[j], half[i])
            worst = max(worst, sc)
    return worst


# ------------------------------------------------------------------ cell list and MC kernels


@numba.njit(cache=True)
def _cell_index(x, L, nc):
    idx = 0
    for k in range(3):
        y = x[k] - L * math.floor(x[k] / L)
        c = int(y / L * nc)
        if c >= nc:
            c = nc - 1
        idx = idx * nc + c
    return idx


@numba.njit(cache=True)
def _build_cells(q, L, nc, cap):
    """Fixed-capacity cell lists; returns (members (nc^3, cap), count, cell_of) or count[0] = -1
    if a cell overflows."""
    n = q.shape[0]
    members = np.empty((nc * nc * nc, cap), dtype=np.int64)
    count = np.zeros(nc * nc * nc, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = _cell_index(q[i], L, nc)
        if count[c] >= cap:
            count[0] = -1
            return members, count, cell_of
        members[c, count[c]] = i
        count[c] += 1
        cell_of[i] = c
    return members, count, cell_of


@numba.njit(cache=True)
def _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
    """Does particle i (at its current q, R) overlap any other particle?  d..Ca: _work()."""
    lo = -1 if nc >= 3 else 0
    hi = 1 if nc >= 2 else 0
    c0 = 0
    c1 = 0
    c2 = 0
    for k in range(3):
        y = q[i, k] - L * math.floor(q[i, k] / L)
        c = min(int(y / L * nc), nc - 1)
        if k == 0:
            c0 = c
        elif k == 1:
            c1 = c
        else:
            c2 = c
    for a in range(lo, hi + 1):
        for b in range(lo, hi + 1):
            for g in range(lo, hi + 1):
                c = (((c0 + a) % nc) * nc + (c1 + b) % nc) * nc + (c2 + g) % nc
                for p in range(count[c]):
                    j = members[c, p]
                    if j != i and _pair_gap(i, j, q, R, kind, half, circ, L, False,
                                            d, t, C, Ca) <= 0.0:
                        return True
    return False


@numba.njit(cache=True)
def _any_overlap_cells(q, R, kind, half, circ, L, nc, cap):
    members, count, cell_of = _build_cells(q, L, nc, cap)
    if count[0] < 0:
        return True
    d, t, C, Ca = _work()
    for i in range(q.shape[0]):
        if _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            return True
    return False


@numba.njit(cache=True)
def _mc_moves(q, theta, R, disp, kind, half, circ, L, nc, members, count, cell_of,
              pick, u, step, rot_step, tally):
    """Metropolis trial moves for hard particles; pick (T,) particle indices, u (T, 5) uniforms.
    tally = [translations tried, accepted, rotations tried, accepted] (updated in place);
    disp accumulates the unwrapped displacement of each centre."""
    old_q = np.empty(3)
    old_t = np.empty(4)
    old_R = np.empty((3, 3))
    nt = np.empty(4)
    d, t, C, Ca = _work()
    for s in range(pick.shape[0]):
        i = pick[s]
        rotate = kind[i] == _CUBE and u[s, 0] < 0.5
        old_q[:] = q[i]
        old_t[:] = theta[i]
        old_R[:, :] = R[i]
        if rotate:
            cz = 2.0 * u[s, 1] - 1.0
            sz = math.sqrt(max(0.0, 1.0 - cz * cz))
            ph = 2.0 * math.pi * u[s, 2]
            ang = rot_step * (2.0 * u[s, 3] - 1.0)
            c = math.cos(0.5 * ang)
            sn = math.sin(0.5 * ang)
            pw, px, py, pz = c, sn * sz * math.cos(ph), sn * sz * math.sin(ph), sn * cz
            tw, tx, ty, tz = old_t[0], old_t[1], old_t[2], old_t[3]
            nt[0] = pw * tw - px * tx - py * ty - pz * tz
            nt[1] = pw * tx + px * tw + py * tz - pz * ty
            nt[2] = pw * ty - px * tz + py * tw + pz * tx
            nt[3] = pw * tz + px * ty - py * tx + pz * tw
            nrm = math.sqrt(nt[0] ** 2 + nt[1] ** 2 + nt[2] ** 2 + nt[3] ** 2)
            for k in range(4):
                theta[i, k] = nt[k] / nrm
            _rot_from_quat(theta[i], R[i])
            tally[2] += 1
        else:
            for k in range(3):
                x = old_q[k] + step * (2.0 * u[s, 1 + k] - 1.0)
                q[i, k] = x - L * math.floor(x / L)
            tally[0] += 1
        if _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            q[i] = old_q
            theta[i] = old_t
            R[i] = old_R
            continue
        if rotate:
            tally[3] += 1
            continue
        tally[1] += 1
        for k in range(3):
            dx = q[i, k] - old_q[k]
            disp[i, k] += dx - L * np.rint(dx / L)
        c_new = _cell_index(q[i], L, nc)
        c_old = cell_of[i]
        if c_new != c_old:
            for p in range(count[c_old]):
                if members[c_old, p] == i:
                    members[c_old, p] = members[c_old, count[c_old] - 1]
                    break
            count[c_old] -= 1
            members[c_new, count[c_new]] = i
            count[c_new] += 1
            cell_of[i] = c_new


# ------------------------------------------------------------------ the MC driver


class HardParticleMC:
    """Metropolis MC of hard spheres and cubes in a periodic box (state is mutated in place).

    shapes: list of HardShape; species (M,) indices into shapes; q (M, 3); theta (M, 4); L; rng a
    numpy Generator.  The configuration given must be free of overlaps.
    """

    def __init__(self, shapes, species, q, theta, L, rng, step=0.2, rot_step=0.2):
        self.shapes = tuple(shapes)
        self.species = np.asarray(species, dtype=np.int64)
        self.kind = np.array([_KINDS[self.shapes[s].kind] for s in self.species], dtype=np.int64)
        self.half = np.array([self.shapes[s].half for s in self.species], dtype=float)
        self.circ = np.array([self.shapes[s].circumradius for s in self.species], dtype=float)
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
        self.nc, self.cap = _cell_grid(self.L, self.circ, self.half, self.n)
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
        nc, cap = _cell_grid(L, self.circ, self.half, self.n)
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


def _cell_grid(L, circ, half, n):
    """Cells per side (cell side >= the largest sum of circumradii) and a safe cell capacity."""
    reach = 2.0 * float(np.max(circ))
    nc = max(1, min(int(L / reach), int(round((4 * n + 27) ** (1.0 / 3.0)))))  # dilute: few cells
    c = L / nc
    rin = float(np.min(half))                 # inscribed-sphere radius (half-side for cubes)
    cap = int((c + 2 * rin) ** 3 / (4.0 / 3.0 * math.pi * rin ** 3)) + 4
    return nc, min(n, cap)


# ------------------------------------------------------------------ initial states


def _lattices(n_sites_min):
    """Candidate lattices: (name, unit-cell basis in cell units, cells per side)."""
    out = []
    for name, basis in (("sc", [[0, 0, 0]]),
                        ("bcc", [[0, 0, 0], [.5, .5, .5]]),
                        ("fcc", [[0, 0, 0], [.5, .5, 0], [.5, 0, .5], [0, .5, .5]])):
        basis = np.array(basis, dtype=float)
        n = int(math.ceil((n_sites_min / len(basis)) ** (1.0 / 3.0) - 1e-9))
        while len(basis) * n ** 3 < n_sites_min:
            n += 1
        out.append((name, basis, n))
    return out


def _lattice_state(shapes, species, L, rng):
    """Lattice sites filled to the count, species shuffled; cubes get random orientations where
    they fit (tried in site order), else stay aligned.  Returns (q, theta) of the best-fitting
    lattice and the factor by which L must grow for it to be overlap free (1.0 if it fits)."""
    M = len(species)
    kind = np.array([_KINDS[shapes[s].kind] for s in species], dtype=np.int64)
    half = np.array([shapes[s].half for s in species], dtype=float)
    circ = np.array([shapes[s].circumradius for s in species], dtype=float)
    best = None
    for name, basis, n in _lattices(M):
        cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
        sites = (cells[:, None, :] + basis[None, :, :] + 0.25).reshape(-1, 3) / n
        chosen = np.sort(rng.choice(len(sites), size=M, replace=False))
        frac = sites[chosen]                               # fractional coordinates
        theta = np.tile(quaternion.IDENTITY, (M, 1))
        grow = _fit_factor(frac, kind, half, circ, L, theta)
        if best is None or grow < best[0]:
            best = (grow, frac, name)
    grow, frac, name = best
    Lg = L * grow
    q = np.ascontiguousarray(frac * Lg)
    theta = np.tile(quaternion.IDENTITY, (M, 1))
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    nc, cap = _cell_grid(Lg, circ, half, M)
    members, count, _ = _build_cells(q, Lg, nc, cap)
    trial = quaternion.random_unit(rng, M)
    for i in range(M):
        if kind[i] != _CUBE:
            theta[i] = trial[i]        # spheres: any orientation
            continue
        old = R[i].copy()
        R[i] = quaternion.rotation_matrix(trial[i])
        if _collides(i, q, R, kind, half, circ, Lg, nc, members, count, *_work()):
            R[i] = old
        else:
            theta[i] = trial[i]
    return q, theta, grow, name


def _fit_factor(frac, kind, half, circ, L, theta):
    """Smallest factor g >= 1 (to 0.2%) such that the aligned lattice frac * L g has no overlap."""
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    M = len(frac)

    def ok(g):
        nc, cap = _cell_grid(L * g, circ, half, M)
        return not _any_overlap_cells(np.ascontiguousarray(frac * L * g), R, kind, half, circ,
                                      L * g, nc, cap)

    if ok(1.0):
        return 1.0
    g = 1.0
    while not ok(g):
        g *= 1.02
    return g * 1.002


def _insertion_state(shapes, species, L, rng, attempts=20000):
    """Random sequential insertion (largest circumradius first); None if a particle fails."""
    M = len(species)
    kind = np.array([_KINDS[shapes[s].kind] for s in species], dtype=np.int64)
    half = np.array([shapes[s].half for s in species], dtype=float)
    circ = np.array([shapes[s].circumradius for s in species], dtype=float)
    q = np.full((M, 3), np.nan)
    theta = quaternion.random_unit(rng, M)
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    nc, cap = _cell_grid(L, circ, half, M)
    members = np.empty((nc ** 3, cap), dtype=np.int64)
    count = np.zeros(nc ** 3, dtype=np.int64)
    order = np.argsort(-circ, kind="stable")
    for i in order:
        for _ in range(max(1, attempts // 256)):
            cand = rng.random((256, 3)) * L
            k = _first_free(i, cand, q, R, kind, half, circ, L, nc, members, count)
            if k >= 0:
                q[i] = cand[k]
                c = _cell_index(q[i], L, nc)
                if count[c] >= cap:
                    return None
                members[c, count[c]] = i
                count[c] += 1
                break
        else:
            return None
    return q, theta


@numba.njit(cache=True)
def _first_free(i, cand, q, R, kind, half, circ, L, nc, members, count):
    d, t, C, Ca = _work()
    for k in range(cand.shape[0]):
        q[i] = cand[k]
        if not _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            return k
    return -1


# ------------------------------------------------------------------ public entry points


def _describe(shapes, counts):
    return " + ".join(f"{c} {s.kind}s" for s, c in zip(shapes, counts) if c)


def equilibrium_configuration(shapes, counts, L, seed, sweeps=300, max_compression_sweeps=20000,
                              phi_option="-rmb_phi"):
    """Equilibrium configuration of counts[k] hard particles shapes[k] in a periodic box of side L.

    shapes: list of HardShape; counts: list of ints (same length); L: box side; seed: int;
    sweeps: MC sweeps at the target density (half adapting the steps, half with frozen steps);
    max_compression_sweeps: budget of the compression of dense states (see HardParticleMC.compress).
    Returns a Packing.  Raises UserError (naming `phi_option`) if phi is outside (0, PHI_MAX], if
    the box is too small for the minimum image, or if the MC cannot reach the state.
    """
    shapes = tuple(shapes)
    counts = [int(c) for c in counts]
    if len(shapes) != len(counts) or any(c < 0 for c in counts) or sum(counts) < 1:
        raise ValueError("shapes and counts must have the same length, counts >= 0, sum >= 1")
    L = float(L)
    vol = sum(c * s.volume for s, c in zip(shapes, counts))
    phi = vol / L ** 3 if L > 0 else math.inf
    what = _describe(shapes, counts)
    if not (0.0 < phi <= PHI_MAX * (1 + 1e-9)):
        raise UserError(f"{phi_option} {phi:.4g}: volume fraction of {what} outside the allowed "
                        f"range (0, {PHI_MAX}]")
    circ_max = max(s.circumradius for s, c in zip(shapes, counts) if c)
    M = sum(counts)
    if L <= MIN_IMAGE_FACTOR * circ_max:
        raise UserError(f"{phi_option} {phi:.4g}: box side L = {L:.4g} for {what} is too small "
                        f"(the minimum image needs L > {MIN_IMAGE_FACTOR:g} x circumradius = "
                        f"{MIN_IMAGE_FACTOR * circ_max:.4g}); use more bodies or a lower phi")
    rng = np.random.default_rng(seed)
    species = rng.permutation(np.repeat(np.arange(len(shapes)), counts))
    has_cubes = any(shapes[s].kind == "cube" for s in set(species.tolist()))

    state = None
    start = "insertion"
    if phi <= LATTICE_PHI * (1 + 1e-9):
        state = _insertion_state(shapes, species, L, rng)
    L0 = L
    if state is None:
        phi0 = min([phi] + [MELT_PHI[s.kind] for s, c in zip(shapes, counts) if c])
        L_melt = L * (phi / phi0) ** (1.0 / 3.0) if phi0 < phi * (1 - 1e-9) else L
        q0, theta0, grow, lattice = _lattice_state(shapes, species, L_melt, rng)
        L0 = L_melt * grow
        start = f"{lattice} lattice" + (f" at phi {vol / L0 ** 3:.3g} + compression"
                                        if L0 > L else "")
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
            phi_got = vol / mc.L ** 3
            raise UserError(f"{phi_option} {phi:.4g}: beyond what MC reaches for {what} "
                            f"(compression stalled at phi = {phi_got:.4g})") from None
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
    rms = float(np.sqrt(np.mean(np.sum(mc.disp ** 2, axis=1))))
    return Packing(q=mc.q.copy(), theta=theta, species=species.copy(), shapes=shapes, L=L,
                   phi=phi, seed=int(seed), start=start, sweeps=int(sweeps),
                   compression_sweeps=int(compression), acceptance=float(acc),
                   rotation_acceptance=float(racc), step=mc.step, rot_step=mc.rot_step,
                   min_gap=float(gmin) if M > 1 else math.inf, rms_displacement=rms)


def overlaps(q, theta, species, shapes, L):
    """Exact all-pairs overlap check (minimum image): list of overlapping pairs (i, j), i < j.
    Touching (zero gap) counts as overlap."""
    return [(i, j) for i, j, _ in overlap_depths(q, theta, species, shapes, L)]


#: Box side standing for unbounded space in the overlap check (L = 0): the minimum-image shift
#: L * floor(d / L + 1/2) is then 0 for every finite offset d.
UNBOUNDED_L = 1e300


def overlap_depths(q, theta, species, shapes, L):
    """Overlapping pairs (i, j, depth), i < j, depth = -gap >= 0 (the separating-axis bound for
    cube pairs): minimum image in a periodic box of side L, unbounded space if L = 0."""
    species = np.asarray(species, dtype=np.int64)
    kind = np.array([_KINDS[shapes[s].kind] for s in species], dtype=np.int64)
    half = np.array([shapes[s].half for s in species], dtype=float)
    circ = np.array([shapes[s].circumradius for s in species], dtype=float)
    R = np.ascontiguousarray(quaternion.rotation_matrix(np.asarray(theta, dtype=float)))
    pairs, _ = _overlap_pairs_brute(np.ascontiguousarray(q, dtype=float), R, kind, half, circ,
                                    float(L) if L > 0 else UNBOUNDED_L)
    return [(int(i), int(j), -float(g)) for i, j, g in pairs]
