"""``plot --figure snapshot``: a picture of the suspension at chosen frames (matplotlib, no PETSc).

Each body is drawn as its surface (:mod:`pyrmb.bodies.surfaces`: cubes as cubes, spheres as 80-face
polyhedra), turned by its quaternion, r = q + R(theta) r_ref, and coloured by its vertical
velocity u_z / U0 on a diverging scale centred on 0 (blue: settling, red: moving up).  The
projection is orthographic and the faces of all bodies are painted back to front (painter's
algorithm) with Lambert shading; a spot marks each round body's +x body axis so that its
rotation shows.  Panel (a) is an oblique view, panel (b) the side view along +y (x across, z
up), both with the periodic box [0, L]^3.

Output per frame k: ``snapshot_<run>_<k>.png``/``.pdf`` and a ``.csv`` of the drawn state.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pyrmb.analysis.plots import NotApplicable, panel_label, plt, save
from pyrmb.errors import UserError
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.bodies.surfaces import body_surface
from pyrmb.io import read_trajectory

__all__ = ["View", "VIEWS", "view_basis", "project_bodies", "draw_bodies", "plot_snapshots", "frame_indices"]

#: Light direction in view coordinates (right, up, towards the viewer), and the shading
#: ambient + diffuse * max(0, n . light) applied to the colour of u_z.
LIGHT = np.array([-0.35, 0.55, 0.76])
AMBIENT, DIFFUSE = 0.45, 0.55
#: A round body's +x body axis is marked by darkening its faces within this angle of it.
MARK_ANGLE = np.deg2rad(28.0)
MARK_SHADE = 0.35


@dataclasses.dataclass(frozen=True)
class View:
    """An orthographic view, as matplotlib's 3D axes define it.

    The camera sits at (cos e cos a, cos e sin a, sin e) from the scene.

    Parameters
    ----------
    azim, elev : float
        Azimuth a and elevation e, in degrees.
    xlabel, ylabel : str
        Labels of the screen axes.
    """

    azim: float
    elev: float
    xlabel: str = ""
    ylabel: str = ""


VIEWS = {"oblique": View(-58.0, 22.0), "side": View(-90.0, 0.0, r"$x / R$", r"$z / R$ (against gravity)")}


def view_basis(view: View):
    """Screen basis of a view.

    Parameters
    ----------
    view : View

    Returns
    -------
    e1, e2, d : ndarray, shape (3,)
        Screen right, screen up and towards-the-viewer unit vectors.
    """
    a, e = np.deg2rad(view.azim), np.deg2rad(view.elev)
    d = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    e1 = np.array([-np.sin(a), np.cos(a), 0.0])
    e2 = np.cross(d, e1)
    return e1, e2, d


def _padded(faces, k):
    """Faces as an (f, k) index array, short faces padded with their last vertex."""
    return np.array([np.concatenate([f, np.repeat(f[-1], k - len(f))]) for f in faces])


def project_bodies(q, theta, species, surfaces, view: View):
    """The visible faces of all bodies, far to near.

    Parameters
    ----------
    q : ndarray, shape (M, 3)
        Centres.
    theta : ndarray, shape (M, 4)
        Unit quaternions.
    species : ndarray of int, shape (M,)
    surfaces : sequence of pyrmb.bodies.surfaces.Surface
        One per species.
    view : View

    Returns
    -------
    dict
        ``polygons`` (n, k, 2) screen coordinates, ``depth`` (n,), ``body`` (n,) index, ``normal``
        (n, 3) lab-frame outward normal, ``marked`` (n,) bool (round bodies' +x axis spot) and
        ``faceted`` (n,) bool.
    """
    e1, e2, d = view_basis(view)
    P = np.stack([e1, e2], axis=1)  # (3, 2)
    R = rotation_matrix(theta)  # (M, 3, 3)
    out = {k: [] for k in ("polygons", "depth", "body", "normal", "marked", "faceted")}
    kmax = max(max(len(f) for f in s.faces) for s in surfaces)
    for s_idx, surf in enumerate(surfaces):
        b = np.flatnonzero(species == s_idx)
        if b.size == 0:
            continue
        F = _padded(surf.faces, kmax)
        W = q[b, None, :] + np.einsum("bij,nj->bni", R[b], surf.vertices)  # (B, n, 3)
        N = np.einsum("bij,fj->bfi", R[b], surf.normals)  # (B, f, 3)
        faces_w = W[:, F]  # (B, f, k, 3)
        vis = N @ d > 1e-9
        mark = (~surf.faceted) & (surf.normals[:, 0] > np.cos(MARK_ANGLE))
        out["polygons"].append((faces_w @ P)[vis])
        out["depth"].append(faces_w.mean(axis=2)[vis] @ d)
        out["body"].append(np.broadcast_to(b[:, None], vis.shape)[vis])
        out["normal"].append(N[vis])
        out["marked"].append(np.broadcast_to(mark, vis.shape)[vis])
        out["faceted"].append(np.full(int(vis.sum()), surf.faceted))
    res = {k: np.concatenate(v) for k, v in out.items()}
    order = np.argsort(res["depth"], kind="stable")
    return {k: v[order] for k, v in res.items()}


def _box_edges(L):
    """12 edges of [0, L]^3: (start, end, the two outward normals of the faces it joins)."""
    edges = []
    for c in range(3):
        a, b = [x for x in range(3) if x != c]
        for sa in (0, 1):
            for sb in (0, 1):
                p0 = np.zeros(3)
                p0[a], p0[b] = sa * L, sb * L
                p1 = p0.copy()
                p1[c] = L
                na, nb = np.zeros(3), np.zeros(3)
                na[a], nb[b] = 2 * sa - 1, 2 * sb - 1
                edges.append((p0, p1, na, nb))
    return edges


def draw_bodies(ax, q, theta, u_z, species, surfaces, L, view: View, norm, cmap):
    """Draw the bodies, and the box when L > 0, into a matplotlib axis.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    q, theta, species, surfaces, view
        As for :func:`project_bodies`.
    u_z : ndarray, shape (M,)
        Vertical velocities, the colour of each body.
    L : float
        Box side (0: no box).
    norm : matplotlib.colors.Normalize
    cmap : matplotlib.colors.Colormap

    Returns
    -------
    dict
        The face data drawn (see :func:`project_bodies`).
    """
    from matplotlib.collections import LineCollection, PolyCollection

    e1, e2, d = view_basis(view)
    P = np.stack([e1, e2], axis=1)
    faces = project_bodies(q, theta, species, surfaces, view)
    light = LIGHT[0] * e1 + LIGHT[1] * e2 + LIGHT[2] * d
    light /= np.linalg.norm(light)
    shade = AMBIENT + DIFFUSE * np.clip(faces["normal"] @ light, 0.0, None)
    shade = np.where(faces["marked"], MARK_SHADE * shade, shade)
    rgb = cmap(norm(u_z[faces["body"]]))[:, :3] * shade[:, None]
    edge = np.where(faces["faceted"][:, None], 0.35 * rgb, rgb)
    if L > 0:
        back, front = [], []
        for p0, p1, na, nb in _box_edges(L):
            seg = np.array([p0 @ P, p1 @ P])
            (front if (na @ d > 1e-9 or nb @ d > 1e-9) else back).append(seg)
        ax.add_collection(LineCollection(back, colors="0.55", linewidths=0.8, linestyles="--", zorder=1))
        ax.add_collection(LineCollection(front, colors="0.15", linewidths=1.0, zorder=3))
        corners = np.array([[i, j, k] for i in (0, L) for j in (0, L) for k in (0, L)]) @ P
    else:
        corners = faces["polygons"].reshape(-1, 2)
    ax.add_collection(
        PolyCollection(faces["polygons"], facecolors=rgb, edgecolors=edge, linewidths=0.3, zorder=2)
    )
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    pad = 0.04 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    return faces


def _axis_triad(ax, view: View):
    """Small x, y, z arrows in the lower left corner of an axis-less panel."""
    e1, e2, _ = view_basis(view)
    o = np.array([0.1, 0.1])
    for i, name in enumerate("xyz"):
        v = np.array([e1[i], e2[i]]) * 0.08
        if np.hypot(*v) < 1e-3:
            continue
        ax.annotate(
            "",
            xy=o + v,
            xytext=o,
            xycoords="axes fraction",
            arrowprops=dict(arrowstyle="-|>", lw=0.8, color="0.2"),
        )
        ax.text(*(o + 1.35 * v), name, transform=ax.transAxes, ha="center", va="center", fontsize=8)


def frame_indices(n_frames: int, frames) -> list[int]:
    """Sorted unique frame indices in [0, n_frames) from indices that may count from the end.

    Parameters
    ----------
    n_frames : int
    frames : iterable of int
        Negative values count from the end.

    Returns
    -------
    list of int

    Raises
    ------
    UserError
        For an index out of range (the option is --frame).
    """
    out = []
    for k in frames:
        j = int(k) + n_frames if int(k) < 0 else int(k)
        if not 0 <= j < n_frames:
            raise UserError(
                f"--frame {k}: the run has {n_frames} frames (0..{n_frames - 1}, or -1 for the last)"
            )
        out.append(j)
    return sorted(set(out))


def plot_snapshots(runs, out_dir, frames=(-1,), stem="snapshot"):
    """The two-panel snapshot of each run and frame.

    Parameters
    ----------
    runs : iterable of str or os.PathLike
        Trajectory paths or folders (see :func:`pyrmb.analysis.ensemble.find_runs`).
    out_dir : str or os.PathLike
    frames : iterable of int
        Frame indices (negative: from the end).
    stem : str
        File name stem.

    Returns
    -------
    list of pathlib.Path
        The files written (PNG, PDF, CSV per frame).
    """
    from matplotlib.colors import TwoSlopeNorm
    from pyrmb.analysis.ensemble import find_runs

    paths = []
    traj_files = find_runs(runs)
    for path in traj_files:
        tr = read_trajectory(path)
        if tr.n_frames == 0:
            raise NotApplicable(f"{tr.path}: no frames to draw")
        surfaces = [body_surface(s.r_ref, s.volume) for s in tr.shapes]
        label = tr.path.parent.name if len(traj_files) == 1 else "_".join(tr.path.parent.parts[-2:])
        for k in frame_indices(tr.n_frames, frames):
            q = tr.read("q", k, k + 1)[0]
            theta = tr.read("theta", k, k + 1)[0]
            u_z = tr.read("u", k, k + 1)[0, :, 2] / tr.U0
            if tr.L > 0:
                q = np.mod(q, tr.L)
            m = max(float(np.abs(u_z).max()), 1e-12)
            norm, cmap = TwoSlopeNorm(0.0, -m, m), plt.get_cmap("RdBu_r")
            fig, axes = plt.subplots(
                1, 2, figsize=(10.0, 4.8), layout="constrained", gridspec_kw=dict(width_ratios=(1.15, 1.0))
            )
            for ax, (name, view), tag in zip(axes, VIEWS.items(), "ab"):
                draw_bodies(ax, q, theta, u_z, tr.species, surfaces, tr.L, view, norm, cmap)
                ax.grid(False)
                if view.xlabel:
                    ax.set_xlabel(view.xlabel)
                    ax.set_ylabel(view.ylabel)
                else:
                    ax.set_axis_off()
                    _axis_triad(ax, view)
                panel_label(ax, tag, f"{name} view")
            sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
            fig.colorbar(sm, ax=axes, shrink=0.85, label=r"$u_z / U_0$ (> 0: moving up)")
            t_ts = float(tr.time[k]) * tr.U0
            fig.suptitle(
                f"{tr.case}: frame {k}, $t$ = {t_ts:.4g} $t_s$, "
                f"{tr.n_bodies} bodies" + (f", box side $L$ = {tr.L:.4g} $R$" if tr.L > 0 else ""),
                fontsize=10,
            )
            rows = [
                (i, tr.species_names[tr.species[i]], *q[i], *theta[i], u_z[i]) for i in range(tr.n_bodies)
            ]
            paths += save(
                fig,
                out_dir,
                f"{stem}_{label}_{k}",
                ["body", "shape", "x/R", "y/R", "z/R", "qw", "qx", "qy", "qz", "u_z/U0"],
                rows,
            )
    return paths
