"""Body models: blob positions in the body frame and the per-shape factors of the preconditioner.

Built-in shapes (docs/numerics.md#built-in-body-models; lengths in units of R, the volume-equivalent
sphere radius):
  sphere42   icosahedron refined once (42 vertices on a sphere of radius RG_SPHERE42), a = s/2
  cube125    5x5x5 filled lattice, spacing 2a, a = A_CUBE125 (the paper's table 1)
  cube125h5  5x5x5 filled lattice, spacing h/5, a = A_CUBE125 (the other reading of the paper)
Any other name is a vertex file (first line ``N [s]``, then N lines ``x y z``; the RMB format).
"""

from dataclasses import dataclass
from functools import cached_property
import os

import numpy as np
import scipy.linalg
from scipy.spatial import cKDTree

from pyrmb.errors import UserError, read_text
from pyrmb.mobility.rpy import rpy_matrix
from pyrmb.option_text import parse_integer, parse_real  # the one rule of numbers in lists and files

__all__ = ["Shape", "load_shape", "BUILTIN_SHAPES", "parse_species", "CUBE_SIDE"]

#: Radius of the 42-blob sphere shell giving translational hydrodynamic radius 1 (RMB literature).
RG_SPHERE42 = 0.8912656
#: Blob radius of the 125-blob cube, the paper's table 1 (r_c).
A_CUBE125 = 0.1746
#: Side of the cube with the volume of the unit sphere, h = (4 pi/3)^(1/3).
CUBE_SIDE = (4.0 * np.pi / 3.0) ** (1.0 / 3.0)
#: Volume of the unit sphere: the volume of every built-in body (R = 1).
UNIT_VOLUME = 4.0 * np.pi / 3.0
#: Two blobs of a vertex file closer than this fraction of the body's size (its largest blob
#: distance from the centroid) are at one position: their rows of the blob mobility coincide.
SAME_POSITION_RTOL = 1e-9


def icosphere42(radius):
    """The 42 points of an icosahedron refined once, on a sphere.

    The 12 icosahedron vertices plus its 30 edge midpoints, projected onto the sphere.

    Parameters
    ----------
    radius : float
        Sphere radius, in units of R.

    Returns
    -------
    ndarray, shape (42, 3)
    """
    g = (1.0 + np.sqrt(5.0)) / 2.0
    v = []
    for s1 in (-1.0, 1.0):
        for s2 in (-1.0, 1.0):
            v += [(0.0, s1, s2 * g), (s1, s2 * g, 0.0), (s2 * g, 0.0, s1)]
    v = np.array(v)
    v /= np.linalg.norm(v, axis=1)[:, None]
    d = np.linalg.norm(v[:, None] - v[None], axis=-1)
    edge = d[d > 1e-12].min()
    i, j = np.nonzero(np.triu(np.abs(d - edge) < 1e-9))
    mid = 0.5 * (v[i] + v[j])
    mid /= np.linalg.norm(mid, axis=1)[:, None]
    return radius * np.vstack([v, mid])


def cube_lattice(n, spacing):
    """A filled cubic lattice centred at the origin.

    Parameters
    ----------
    n : int
        Points per edge.
    spacing : float
        Lattice spacing, in units of R.

    Returns
    -------
    ndarray, shape (n**3, 3)
    """
    x = (np.arange(n) - (n - 1) / 2.0) * spacing
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


def min_distance(r):
    """Smallest distance between two distinct points.

    Parameters
    ----------
    r : ndarray, shape (n, 3), n >= 2

    Returns
    -------
    float
    """
    d = np.linalg.norm(r[:, None] - r[None], axis=-1)
    return d[~np.eye(len(r), dtype=bool)].min()


def coincident_pair(r, rtol=SAME_POSITION_RTOL):
    """The first pair of points at one position, if any.

    Parameters
    ----------
    r : ndarray, shape (n, 3)
        Points centred on their centroid, in units of R.
    rtol : float
        Points closer than rtol times the largest distance from the origin count as one.

    Returns
    -------
    (int, int) or None
        Indices i < j of the first such pair (smallest i, then j), None if there is none.
    """
    if len(r) < 2:
        return None
    size = float(np.linalg.norm(r, axis=1).max())
    pairs = cKDTree(r).query_pairs(rtol * size, output_type="ndarray")
    if not len(pairs):
        return None
    i, j = min(map(tuple, pairs.tolist()))
    return i, j


def body_kinematics(r):
    """Kinematic matrix K of one body: K U = u + omega x r for every blob.

    Parameters
    ----------
    r : ndarray, shape (n, 3)
        Blob offsets from the body's centre.

    Returns
    -------
    ndarray, shape (3n, 6)
        Rows blob by blob (x, y, z), columns (u, omega).
    """
    n = len(r)
    K = np.zeros((n, 3, 6))
    K[:, :, :3] = np.eye(3)
    # omega x r = -[r]_x omega
    K[:, 0, 4], K[:, 0, 5] = r[:, 2], -r[:, 1]
    K[:, 1, 3], K[:, 1, 5] = -r[:, 2], r[:, 0]
    K[:, 2, 3], K[:, 2, 4] = r[:, 1], -r[:, 0]
    return K.reshape(3 * n, 6)


@dataclass(frozen=True, eq=False)
class Shape:
    """A rigid multiblob body model in its body frame (centroid at the origin).

    Parameters
    ----------
    name : str
        Shape name (built-in name, or the vertex file's stem).
    r_ref : ndarray, shape (n, 3)
        Blob offsets in the body frame, in units of R.
    a : float
        Blob radius, in units of R.
    volume : float
        Body volume (used by the Monte Carlo and for phi), in units of R^3.
    kind : {'sphere', 'cube', 'generic'}
        The hard-particle geometry of the Monte Carlo.
    size : float
        Radius (sphere), side (cube) or circumradius + a (generic), in units of R.
    eta : float
        Viscosity.
    source : str
        ``'builtin'``, ``'h5'`` or the vertex file's absolute path.
    """

    name: str
    r_ref: np.ndarray
    a: float
    volume: float
    kind: str
    size: float
    eta: float = 1.0
    source: str = "builtin"

    @property
    def n_blobs(self):
        """Number of blobs n."""
        return len(self.r_ref)

    @cached_property
    def K_ref(self):
        """Body-frame kinematic matrix, shape (3n, 6)."""
        return body_kinematics(self.r_ref)

    @cached_property
    def factors(self):
        """Body-frame factors of the free-space self-mobility (docs/numerics.md#per-shape-factors).

        Returns
        -------
        dict
            ``Minv`` = M_ref^-1 (3n, 3n) from its Cholesky factor; ``W`` = Minv K_ref (3n, 6);
            ``Ninv`` = K_ref^T Minv K_ref (6, 6); ``N`` = Ninv^-1 (6, 6), the free-space body
            mobility.  The matrices are symmetrised.
        """
        M = rpy_matrix(self.r_ref, self.a, self.eta)
        try:
            chol = scipy.linalg.cho_factor(M)  # checks that M is finite
            Minv = scipy.linalg.cho_solve(chol, np.eye(len(M)))
            Minv = 0.5 * (Minv + Minv.T)
            W = Minv @ self.K_ref
            Ninv = self.K_ref.T @ W
            N = np.linalg.inv(0.5 * (Ninv + Ninv.T))
        except (np.linalg.LinAlgError, ValueError):
            raise UserError(self._singular()) from None
        if not (np.all(np.isfinite(Minv)) and np.all(np.isfinite(N))):
            raise UserError(self._singular())
        return {"Minv": Minv, "W": W, "N": 0.5 * (N + N.T), "Ninv": 0.5 * (Ninv + Ninv.T)}

    def _singular(self):
        """The message for a body whose blob or body mobility cannot be inverted."""
        close = f", smallest blob distance {min_distance(self.r_ref):g}" if self.n_blobs > 1 else ""
        return (
            f"shape '{self.name}' ({self.source}): its mobility matrix cannot be inverted (blob "
            f"radius {self.a:g}{close}): blobs too close together, or coordinates out of range"
        )

    @property
    def body_mobility(self):
        """Free-space mobility N_ref of the lone body in its body frame, shape (6, 6)."""
        return self.factors["N"]

    @property
    def translational_radius(self):
        """Translational hydrodynamic radius R_h = 1 / (6 pi eta <N_tt>), <.> the diagonal's mean."""
        return 1.0 / (6.0 * np.pi * self.eta * np.trace(self.body_mobility[:3, :3]) / 3.0)

    @property
    def rotational_radius(self):
        """Rotational hydrodynamic radius R_r = (8 pi eta <N_rr>)^(-1/3)."""
        return (8.0 * np.pi * self.eta * np.trace(self.body_mobility[3:, 3:]) / 3.0) ** (-1.0 / 3.0)

    def describe(self):
        """The shape's name, blob count, blob radius, volume, kind and source as a dict."""
        return dict(
            name=self.name,
            n_blobs=self.n_blobs,
            a=self.a,
            volume=self.volume,
            kind=self.kind,
            source=self.source,
        )


def _sphere42(eta):
    """The built-in sphere42 (blob radius half the smallest blob distance)."""
    r = icosphere42(RG_SPHERE42)
    return Shape("sphere42", r, 0.5 * min_distance(r), UNIT_VOLUME, "sphere", 1.0, eta)


def _cube125(eta):
    """The built-in cube125 (spacing 2a, a = A_CUBE125)."""
    r = cube_lattice(5, 2.0 * A_CUBE125)
    return Shape("cube125", r, A_CUBE125, UNIT_VOLUME, "cube", CUBE_SIDE, eta)


def _cube125h5(eta):
    """The built-in cube125h5 (spacing CUBE_SIDE / 5, a = A_CUBE125)."""
    r = cube_lattice(5, CUBE_SIDE / 5.0)
    return Shape("cube125h5", r, A_CUBE125, UNIT_VOLUME, "cube", CUBE_SIDE, eta)


BUILTIN_SHAPES = {"sphere42": _sphere42, "cube125": _cube125, "cube125h5": _cube125h5}


def _vertex_lines(path):
    """The non-blank lines of a vertex file, comments removed: [(line number, [words])].

    Raises
    ------
    UserError
        For a file that is missing, unreadable or not text.
    """
    if os.path.isdir(path):
        raise UserError(f"vertex file '{path}' is a folder, not a file")
    if not os.path.isfile(path):
        raise UserError(
            f"vertex file '{path}' does not exist (shapes are one of "
            f"{', '.join(BUILTIN_SHAPES)} or a vertex file)"
        )
    text = read_text(path, "vertex file")
    lines = [(k, ln.split("#")[0].split()) for k, ln in enumerate(text.splitlines(), 1)]
    return [(k, words) for k, words in lines if words]


def _vertex_number(path, k, word, what):
    """The number of one word of line k of a vertex file (UserError naming the line if none)."""
    try:
        return parse_real(word)
    except ValueError:
        raise UserError(f"{path}:{k}: malformed {what} '{word}': not a number") from None


def read_vertex_file(path, blob_radius=0.0, eta=1.0, volume=UNIT_VOLUME):
    """Read a shape from a vertex file: line 1 ``N [s]``, then N lines ``x y z`` (body frame).

    Blank lines and ``#`` comments are skipped.  The offsets are re-centred on their centroid.

    Parameters
    ----------
    path : str
        The vertex file.
    blob_radius : float
        Blob radius in units of R if > 0; else s/2 from the header, else half the smallest blob
        distance.
    eta : float
        Viscosity.
    volume : float
        Body volume, in units of R^3.

    Returns
    -------
    Shape
        Of kind ``'generic'``.

    Raises
    ------
    UserError
        Naming the file (and line) for a missing, unreadable or malformed file, a header count
        that is not the number of blob lines, two blobs at one position, blobs on one line, or
        no way to find the blob radius.
    """
    lines = _vertex_lines(path)
    expected = "expected 'N [s]' then N lines 'x y z'"
    if not lines:
        raise UserError(f"vertex file '{path}': malformed (no header line); {expected}")
    k0, head = lines[0]
    if len(head) > 2:
        raise UserError(f"{path}:{k0}: malformed header '{' '.join(head)}'; {expected}")
    try:
        n = parse_integer(head[0])
    except ValueError:
        raise UserError(f"{path}:{k0}: malformed header: blob count '{head[0]}' is not an integer") from None
    s = _vertex_number(path, k0, head[1], "blob spacing") if len(head) > 1 else 0.0
    if n < 1:
        raise UserError(f"{path}:{k0}: header says {n} blobs; a body needs 1 or more")
    if not np.isfinite(s) or s < 0:
        raise UserError(f"{path}:{k0}: blob spacing s = {head[1]} is not a finite number >= 0")
    body = lines[1:]
    if len(body) != n:
        where = f" (lines {body[0][0]}-{body[-1][0]})" if body else ""
        raise UserError(
            f"vertex file '{path}': header says {n} blobs (line {k0}), found {len(body)} "
            f"blob lines{where}; {expected}"
        )
    for k, words in body:
        if len(words) != 3:
            raise UserError(
                f"{path}:{k}: malformed blob line '{' '.join(words)}': expected 3 numbers 'x y z'"
            )
    r = np.array([[_vertex_number(path, k, w, "coordinate") for w in words] for k, words in body])
    bad = np.flatnonzero(~np.all(np.isfinite(r), axis=1))
    if bad.size:
        k, words = body[bad[0]]
        raise UserError(f"{path}:{k}: blob position ({', '.join(words)}) is not finite")
    with np.errstate(over="ignore", invalid="ignore"):
        r -= r.mean(axis=0)
        size = np.linalg.norm(r, axis=1).max()
    if not np.isfinite(size):
        raise UserError(
            f"vertex file '{path}': blob coordinates out of range (their distances from the "
            "centroid overflow)"
        )
    same = coincident_pair(r)
    if same is not None:
        (ki, wi), (kj, _) = body[same[0]], body[same[1]]
        raise UserError(
            f"vertex file '{path}': lines {ki} and {kj} put two blobs at one position "
            f"({', '.join(wi)}); every blob needs a position of its own"
        )
    if np.linalg.matrix_rank(body_kinematics(r)) < 6:
        raise UserError(
            f"vertex file '{path}': its {n} blob(s) lie on one line, so a rotation about that line "
            "moves no blob and the body's mobility is singular; a rigid body needs 3 or more "
            "blobs not on one line"
        )
    a = blob_radius if blob_radius > 0 else (0.5 * s if s > 0 else (0.5 * min_distance(r) if n > 1 else 0.0))
    if a <= 0:
        raise UserError(
            f"vertex file '{path}': give the blob radius with -rmb_blob_radius "
            "(single blob and no spacing s in the header)"
        )
    circ = float(np.linalg.norm(r, axis=1).max()) + a
    name = os.path.splitext(os.path.basename(path))[0]
    return Shape(name, r, a, volume, "generic", circ, eta, source=os.path.abspath(path))


def load_shape(name, blob_radius=0.0, eta=1.0, base_dir="."):
    """A built-in shape by name, or a shape from a vertex file.

    Parameters
    ----------
    name : str
        A name of ``BUILTIN_SHAPES`` or a vertex file path.
    blob_radius : float
        Blob radius of a vertex file (see :func:`read_vertex_file`).
    eta : float
        Viscosity.
    base_dir : str
        Folder that a relative vertex file path is relative to.

    Returns
    -------
    Shape

    Raises
    ------
    UserError
        For an unknown name that is no vertex file.
    """
    if name in BUILTIN_SHAPES:
        return BUILTIN_SHAPES[name](eta)
    if not (name.endswith(".vertex") or os.sep in name or os.path.exists(os.path.join(base_dir, name))):
        raise UserError(
            f"unknown shape '{name}': use one of {', '.join(BUILTIN_SHAPES)} or the path of a vertex file"
        )
    return read_vertex_file(os.path.join(base_dir, name), blob_radius, eta)


def parse_species(spec, blob_radius=0.0, eta=1.0):
    """Parse ``-rmb_shapes``, e.g. ``sphere42:75,cube125:75``.

    Parameters
    ----------
    spec : str
        Comma-separated ``SHAPE:COUNT`` items.
    blob_radius, eta : float
        As for :func:`load_shape`.

    Returns
    -------
    shapes : list of Shape
    counts : list of int
        Bodies of each shape, each >= 1.

    Raises
    ------
    UserError
        For a malformed item or count.
    """
    shapes, counts = [], []
    for item in spec.split(","):
        item = item.strip()
        name, sep, count = item.rpartition(":")
        if not sep:
            raise UserError(f"-rmb_shapes '{spec}': item '{item}' must be SHAPE:COUNT")
        try:
            c = parse_integer(count)
        except ValueError:
            raise UserError(f"-rmb_shapes '{spec}': count '{count}' is not an integer") from None
        if c < 1:
            raise UserError(f"-rmb_shapes '{spec}': count {c} must be >= 1")
        shapes.append(load_shape(name, blob_radius, eta))
        counts.append(c)
    return shapes, counts
