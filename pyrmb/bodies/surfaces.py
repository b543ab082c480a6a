"""Drawable surfaces of the bodies: the convex hull of a shape's blobs, scaled to its volume.

A body is drawn as the convex hull of its reference blob positions ``r_ref`` (body frame),
scaled about its centre so that the hull's volume equals the body's volume V (the volume used
for phi).  For the built-in shapes this gives the intended solids: ``cube125`` -> a cube of side
V^(1/3) (the hull of the 5x5x5 lattice is a cube), ``sphere42`` -> the 80-face geodesic
polyhedron of the 42 shell blobs.  Coplanar hull triangles are merged into one planar polygon,
so a cube has 6 square faces.  Shapes whose blobs do not span three dimensions are drawn as the
volume-equivalent 80-face sphere.

Used by the matplotlib snapshots (:mod:`pyrmb.analysis.snapshot`) and by the glyph files that
ParaView reads next to ``trajectory.xdmf`` (:mod:`pyrmb.io.xdmf`).  No PETSc.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["Surface", "body_surface", "vtp_text"]

#: Two hull facets are one polygon when their unit normals and plane offsets agree to this.
COPLANAR_TOL = 1e-6


@dataclasses.dataclass(frozen=True, eq=False)
class Surface:
    """A closed convex polyhedron in the body frame (lengths in units of R).

    Parameters
    ----------
    vertices : ndarray, shape (n, 3)
    faces : tuple of ndarray of int
        Vertex indices of each face, counter-clockwise seen from outside.
    normals : ndarray, shape (f, 3)
        Outward unit normals.
    faceted : bool
        True when the faces are few planar polygons (cube-like: edges are worth drawing), False
        for a tessellated round body.
    """

    vertices: np.ndarray
    faces: tuple
    normals: np.ndarray
    faceted: bool

    @property
    def volume(self) -> float:
        """Enclosed volume: the sum over faces of (centroid . normal) area / 3."""
        v = 0.0
        for f, n in zip(self.faces, self.normals):
            p = self.vertices[f]
            area = 0.5 * np.linalg.norm(np.sum(np.cross(p, np.roll(p, -1, axis=0)), axis=0))
            v += area * float(p.mean(axis=0) @ n) / 3.0
        return v


def _hull_polygons(points: np.ndarray):
    """Convex hull of ``points`` as (vertices, faces, normals), coplanar triangles merged."""
    hull = ConvexHull(points)
    eq = hull.equations  # (t, 4): n . x + c = 0, n outward
    used = np.zeros(len(eq), dtype=bool)
    faces, normals = [], []
    for t in range(len(eq)):
        if used[t]:
            continue
        same = np.all(np.abs(eq - eq[t]) < COPLANAR_TOL, axis=1) & ~used
        used |= same
        idx = np.unique(hull.simplices[same].ravel())
        n = eq[t, :3] / np.linalg.norm(eq[t, :3])
        p = points[idx]
        c = p.mean(axis=0)
        e1 = p[0] - c
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        order = np.argsort(np.arctan2((p - c) @ e2, (p - c) @ e1))
        faces.append(idx[order])
        normals.append(n)
    return points, tuple(faces), np.array(normals)


def body_surface(r_ref, volume: float) -> Surface:
    """The surface drawn for a shape: the convex hull of its blobs, scaled to the body volume.

    The hull of `r_ref` is scaled by (V / V_hull)^(1/3); interior blobs are dropped.

    Parameters
    ----------
    r_ref : array_like, shape (n, 3)
        Blob offsets in the body frame, in units of R.
    volume : float
        Body volume V, in units of R^3.

    Returns
    -------
    Surface
    """
    r = np.asarray(r_ref, dtype=float).reshape(-1, 3)
    r = r - r.mean(axis=0)
    try:
        if len(r) < 4:
            raise QhullError("fewer than 4 blobs")
        pts, faces, normals = _hull_polygons(r)
    except (QhullError, ValueError):
        from pyrmb.bodies.shapes import icosphere42  # imported here: it pulls in numba

        pts, faces, normals = _hull_polygons(icosphere42(1.0))
    keep = np.unique(np.concatenate(faces))
    remap = np.full(len(pts), -1)
    remap[keep] = np.arange(keep.size)
    s = Surface(pts[keep], tuple(remap[f] for f in faces), normals, faceted=len(faces) <= 32)
    scale = (float(volume) / s.volume) ** (1.0 / 3.0)
    return dataclasses.replace(s, vertices=s.vertices * scale)


def vtp_text(surface: Surface) -> str:
    """A surface as a VTK XML PolyData file (ASCII): points and polygons.

    No normals: ParaView shades each face flat from its geometry, which stays right after the
    glyph rotation.

    Parameters
    ----------
    surface : Surface

    Returns
    -------
    str
    """
    conn = np.concatenate(surface.faces)
    offsets = np.cumsum([len(f) for f in surface.faces])

    def arr(a, fmt):
        return " ".join(fmt.format(x) for x in np.asarray(a).ravel())

    return (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        "  <PolyData>\n"
        f'    <Piece NumberOfPoints="{len(surface.vertices)}" NumberOfVerts="0" NumberOfLines="0" '
        f'NumberOfStrips="0" NumberOfPolys="{len(surface.faces)}">\n'
        '      <Points>\n        <DataArray type="Float64" NumberOfComponents="3" format="ascii">'
        f"{arr(surface.vertices, '{:.10g}')}</DataArray>\n      </Points>\n"
        "      <Polys>\n"
        f'        <DataArray type="Int64" Name="connectivity" format="ascii">{arr(conn, "{:d}")}</DataArray>\n'
        f'        <DataArray type="Int64" Name="offsets" format="ascii">{arr(offsets, "{:d}")}</DataArray>\n'
        "      </Polys>\n"
        "    </Piece>\n  </PolyData>\n</VTKFile>\n"
    )
