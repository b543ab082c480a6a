"""ParaView (Debian's paraview 5.11, headless under xvfb) reads and draws what a run writes.

Slow: every test starts pvpython (about 5 s each).  ``./rmb.sh slow`` installs paraview and
xvfb when they are missing; without them these tests fail (they are not skipped).
"""

import json
import math
import os
import shutil
import subprocess

import h5py
import matplotlib.image as mpimg
import numpy as np
import pytest

from bodies_run import random_mixture_run, write_bodies_run
from conftest import ROOT, child_env
from pyrmb.bodies.quaternion import from_axis_angle
from pyrmb.bodies.shapes import CUBE_SIDE

pytestmark = pytest.mark.slow

CHECKS = os.path.join(ROOT, "tests", "paraview_checks.py")
SCENE = os.path.join(ROOT, "pyrmb", "paraview_scene.py")


def pvpython(*args, timeout=180):
    """Run ``xvfb-run -a pvpython ARGS``; two retries when the X server was not up in time (seen under load)."""
    for tool in ("pvpython", "xvfb-run"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} not found: ./rmb.sh slow installs the Debian packages paraview and xvfb")
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1200x24", "pvpython", *map(str, args)]
    for attempt in range(3):
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=child_env())
        if p.returncode == 0 or "bad X server connection" not in p.stdout + p.stderr:
            break
    assert p.returncode == 0, f"{' '.join(cmd)} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


@pytest.fixture(scope="module")
def mixture(tmp_path_factory):
    """27 spheres and cubes, random orientations, 4 frames, in a box of side 9."""
    d = tmp_path_factory.mktemp("mix")
    random_mixture_run(d, M=27, T=4, L=9.0)
    return d


def test_default_reader_shows_every_body_array_and_frame(mixture, tmp_path):
    out = tmp_path / "dump.json"
    pvpython(CHECKS, "dump", mixture, out)
    got = json.loads(out.read_text())
    assert got["reader"] == "Xdmf3ReaderS"  # what File > Open picks for .xdmf
    with h5py.File(mixture / "trajectory.h5", "r") as f:
        time = f["frames/time"][:]
        assert [fr["time"] for fr in got["frames"]] == pytest.approx(time.tolist(), abs=0)
        species = f["species"][:]
        for k, fr in enumerate(got["frames"]):
            m = species.size
            assert fr["n_points"] == m and fr["n_cells"] == m
            assert np.array_equal(np.array(fr["points"]), f["frames/q"][k])
            assert set(fr["arrays"]) == {"u", "omega", "theta", "species"}
            for name in ("u", "omega", "theta"):
                assert np.array_equal(np.array(fr["arrays"][name]), f["frames"][name][k]), (k, name)
            assert np.array_equal(np.array(fr["arrays"]["species"]), species)


def test_scene_script_renders_a_png_of_the_requested_size(mixture, tmp_path):
    png = tmp_path / "scene.png"
    pvpython(SCENE, mixture, "-o", png, "--size", 640, 480, "--frame", 2)
    img = mpimg.imread(png)[..., :3]
    assert img.shape[:2] == (480, 640)
    colours = np.unique((img * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200  # shaded bodies, a colour scale, the box
    white = np.all(img > 0.98, axis=2)
    assert 0.05 < 1 - white.mean() < 0.9  # something drawn, not everything
    blue = (img[..., 2] - img[..., 0]) > 0.15  # settling bodies (u_z < 0) are blue
    assert blue.mean() > 0.02


def test_cubes_are_turned_by_their_quaternion(tmp_path):
    """ParaView turns cubes by their quaternion.

    Three cubes seen from +z, parallel projection: the identity shows a square of side h,
    45 degrees about z a diamond of diagonal h sqrt(2), 30 degrees about x an h x h(cos + sin)
    rectangle.  (Reading theta as (x, y, z, w) instead would turn the second one about x.)
    """
    L, h = 12.0, CUBE_SIDE
    q = np.array([[[2.0, 6.0, 6.0], [6.0, 6.0, 6.0], [10.0, 6.0, 6.0]]])
    theta = np.array(
        [
            [
                [1.0, 0, 0, 0],
                from_axis_angle([0, 0, 1.0], math.pi / 4),
                from_axis_angle([1.0, 0, 0], math.pi / 6),
            ]
        ]
    )
    u = np.tile([0.0, 0.0, -1.0], (1, 3, 1))
    write_bodies_run(tmp_path, q, theta, u, np.array([1, 1, 1]), L)
    W = H = 800
    scale = 5.0  # half-height of the view, in R
    png = tmp_path / "top.png"
    pvpython(CHECKS, "top", tmp_path, png, W, H, scale)
    img = mpimg.imread(png)[..., :3]
    drawn = np.any(img < 0.9, axis=2)
    px = H / (2 * scale)  # pixels per R
    # the view is centred on the bodies' bounds: x in [2, 10] -> centre 6
    expected = [
        (h, h),
        (h * math.sqrt(2), h * math.sqrt(2)),
        (h, h * (math.cos(math.pi / 6) + math.sin(math.pi / 6))),
    ]
    for (x, y, _), (ex, ey) in zip(q[0], expected):
        cx = W / 2 + (x - 6.0) * px
        band = drawn[:, max(0, int(cx - 1.2 * px)) : int(cx + 1.2 * px)]
        cols = np.flatnonzero(band.any(axis=0))
        rows = np.flatnonzero(band.any(axis=1))
        assert cols.size and rows.size, f"nothing drawn at x = {x}"
        width, height = (cols[-1] - cols[0] + 1) / px, (rows[-1] - rows[0] + 1) / px
        assert width == pytest.approx(ex, abs=3 / px) and height == pytest.approx(ey, abs=3 / px), (
            x,
            width,
            height,
        )
