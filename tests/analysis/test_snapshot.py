"""``plot --figure snapshot``: bodies drawn where they are, turned by their quaternion, coloured by u_z."""

import math
import struct

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.colors import TwoSlopeNorm
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from bodies_run import random_mixture_run, shape_records, write_bodies_run
from pyrmb.analysis.cli import main_plot
from pyrmb.analysis.plots import plt
from pyrmb.analysis.snapshot import View, draw_bodies, frame_indices, project_bodies
from pyrmb.errors import UserError
from pyrmb.bodies.quaternion import from_axis_angle, random_unit
from pyrmb.bodies.shapes import CUBE_SIDE
from pyrmb.bodies.surfaces import body_surface

TOP = View(-90.0, 90.0)  # screen x = lab x, screen y = lab y
SIDE = View(-90.0, 0.0)  # screen x = lab x, screen y = lab z


def png_dpi(path):
    """Horizontal resolution in dots per inch from the PNG pHYs chunk (pixels per metre)."""
    data = path.read_bytes()
    i = data.index(b"pHYs")
    ppm_x, _, unit = struct.unpack(">IIB", data[i + 4 : i + 13])
    assert unit == 1
    return ppm_x * 0.0254


def surfaces(names=("sphere42", "cube125")):
    return [body_surface(s["r_ref"], s["volume"]) for s in shape_records(names)]


def render(q, theta, u_z, species, L, view, size=(6.0, 6.0), dpi=100):
    """draw_bodies into a borderless figure -> (RGB array, data -> pixel function)."""
    fig = plt.figure(figsize=size, dpi=dpi)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_axis_off()
    m = max(np.abs(u_z).max(), 1e-12)
    draw_bodies(
        ax,
        np.asarray(q, float),
        np.asarray(theta, float),
        np.asarray(u_z, float),
        np.asarray(species),
        surfaces(),
        L,
        view,
        TwoSlopeNorm(0.0, -m, m),
        plt.get_cmap("RdBu_r"),
    )
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(float) / 255
    h = img.shape[0]

    def to_px(x, y):
        px, py = ax.transData.transform((x, y))
        return px, h - py  # image rows count from the top

    plt.close(fig)
    return img, to_px


def test_snapshot_of_a_short_run_via_plot(tmp_path, capsys):
    random_mixture_run(tmp_path / "run", M=8, T=3, L=6.0)
    assert (
        main_plot(
            [
                str(tmp_path / "run"),
                "-o",
                str(tmp_path / "fig"),
                "--figure",
                "snapshot",
                "--frame",
                "0",
                "--frame",
                "-1",
            ]
        )
        == 0
    )
    for k in (0, 2):
        png = tmp_path / "fig" / f"snapshot_run_{k}.png"
        assert png_dpi(png) >= 150
        img = mpimg.imread(png)
        assert img.shape[1] >= 1500 and img.shape[0] >= 700
        assert (tmp_path / "fig" / f"snapshot_run_{k}.csv").read_text().count("\n") == 8 + 1
    assert "snapshot" in capsys.readouterr().out
    assert (
        main_plot(
            [str(tmp_path / "run"), "-o", str(tmp_path / "fig"), "--figure", "snapshot", "--frame", "3"]
        )
        == 2
    )
    assert "--frame 3: the run has 3 frames" in capsys.readouterr().err
    assert (
        main_plot([str(tmp_path / "run"), "-o", str(tmp_path / "fig"), "--figure", "usedt", "--frame", "1"])
        == 2
    )
    assert "for --figure snapshot only" in capsys.readouterr().err


def test_frame_indices():
    assert frame_indices(10, [-1, 0, 3, 3]) == [0, 3, 9]
    with pytest.raises(UserError, match="--frame -11"):
        frame_indices(10, [-11])


def test_colour_follows_u_z():
    """The colour of a body follows its u_z.

    Three spheres side by side, u_z = -1, 0, +1 (U0 = 1): the red-minus-blue of the pixels at
    their centres increases with u_z, negative for the settling one, positive for the rising one.
    """
    q = [[2.0, 3.0, 3.0], [5.0, 3.0, 3.0], [8.0, 3.0, 3.0]]
    theta = np.tile([1.0, 0, 0, 0], (3, 1))
    u_z = np.array([-1.0, 0.0, 1.0])
    img, to_px = render(q, theta, u_z, [0, 0, 0], 10.0, SIDE)
    redness = []
    for x, _, z in q:
        c, r = to_px(x + 0.3, z + 0.3)  # off the centre: clear of the +x body-axis spot
        patch = img[int(r) - 2 : int(r) + 3, int(c) - 2 : int(c) + 3].reshape(-1, 3).mean(axis=0)
        redness.append(patch[0] - patch[2])
    assert redness[0] < -0.1 and redness[2] > 0.1
    assert redness[0] < redness[1] < redness[2]


def test_cube_faces_are_the_rotated_cube():
    """The drawn cube faces are those of the rotated cube.

    For random rotations, every visible polygon vertex is a corner R(theta) (+-h/2)^3 + q
    (corners computed with scipy's rotation, scalar-last), and the outline is the hull of the
    projected corners.
    """
    h = CUBE_SIDE
    corners = h / 2 * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    rng = np.random.default_rng(4)
    for theta in random_unit(rng, 5):
        q = np.array([[1.0, 2.0, 3.0]])
        faces = project_bodies(q, theta[None], np.array([1]), surfaces(), TOP)
        lab = Rotation.from_quat(np.r_[theta[1:], theta[0]]).apply(corners) + q[0]
        expected = lab[:, :2]  # top view: screen (x, y) = lab (x, y)
        got = faces["polygons"].reshape(-1, 2)
        dist = np.linalg.norm(got[:, None] - expected[None], axis=-1).min(axis=1)
        assert dist.max() < 1e-12
        assert ConvexHull(got).volume == pytest.approx(ConvexHull(expected).volume, rel=1e-12)
        assert 1 <= len(faces["polygons"]) <= 3  # a convex body shows at most 3 faces of a cube


def test_cube_turned_45_degrees_is_a_diamond_in_pixels():
    """Top view of two cubes: identity -> a square of side h, 45 degrees about z -> extent h sqrt 2."""
    h = CUBE_SIDE
    q = [[2.5, 2.5, 2.5], [7.5, 2.5, 2.5]]
    theta = [[1.0, 0, 0, 0], from_axis_angle([0, 0, 1.0], math.pi / 4)]
    img, to_px = render(q, theta, np.array([-1.0, -1.0]), [1, 1], 10.0, TOP, dpi=100)
    drawn = np.any(img < 0.85, axis=2)
    x0, _ = to_px(0.0, 0.0)
    x1, _ = to_px(1.0, 0.0)
    px = x1 - x0  # pixels per R
    for (x, y, _), ext in zip(q, (h, h * math.sqrt(2))):
        c, r = to_px(x, y)
        win = drawn[int(r - 1.3 * px) : int(r + 1.3 * px), int(c - 1.3 * px) : int(c + 1.3 * px)]
        cols, rows = np.flatnonzero(win.any(axis=0)), np.flatnonzero(win.any(axis=1))
        assert (cols[-1] - cols[0] + 1) / px == pytest.approx(ext, abs=3 / px)
        assert (rows[-1] - rows[0] + 1) / px == pytest.approx(ext, abs=3 / px)


def test_bodies_drawn_inside_the_box_even_when_stored_outside(tmp_path):
    """Centres are wrapped into [0, L): a body stored at x = L + 1 is drawn at x = 1."""
    q = np.array([[[11.0, 5.0, 5.0]]])
    write_bodies_run(tmp_path, q, [[[1.0, 0, 0, 0]]], [[[0, 0, -1.0]]], np.array([0]), 10.0)
    assert main_plot([str(tmp_path), "-o", str(tmp_path / "f"), "--figure", "snapshot"]) == 0
    rows = (tmp_path / "f" / f"snapshot_{tmp_path.name}_0.csv").read_text().splitlines()
    assert float(rows[1].split(",")[2]) == pytest.approx(1.0)


def test_surfaces_are_the_bodies():
    """The surfaces drawn are those of the bodies.

    cube125 -> a cube of side h = (4 pi/3)^(1/3) with 6 square faces; sphere42 -> a closed
    polyhedron of volume 4 pi/3 whose vertices lie on one sphere; the .vtp files ParaView reads
    hold those points and faces.
    """
    import xml.etree.ElementTree as ET
    from pyrmb.bodies.surfaces import vtp_text

    cube, sphere = (body_surface(s["r_ref"], s["volume"]) for s in shape_records(("cube125", "sphere42")))
    assert len(cube.faces) == 6 and all(len(f) == 4 for f in cube.faces) and cube.faceted
    assert np.allclose(np.abs(cube.vertices), CUBE_SIDE / 2, atol=1e-12)
    assert sphere.volume == pytest.approx(4 * math.pi / 3, rel=1e-12) and not sphere.faceted
    r = np.linalg.norm(sphere.vertices, axis=1)
    assert np.ptp(r) < 1e-12 * r.mean()
    for surf in (cube, sphere):  # outward normals: centroid . n > 0 on every face
        assert all(surf.vertices[f].mean(axis=0) @ n > 0 for f, n in zip(surf.faces, surf.normals))
        piece = ET.fromstring(vtp_text(surf)).find("PolyData/Piece")
        assert int(piece.get("NumberOfPoints")) == len(surf.vertices)
        assert int(piece.get("NumberOfPolys")) == len(surf.faces)
        pts = np.array(piece.find("Points/DataArray").text.split(), float).reshape(-1, 3)
        assert np.allclose(pts, surf.vertices, rtol=1e-9, atol=1e-12)
