r"""Render the bodies of a run with ParaView: ``pvpython pyrmb/io/paraview_scene.py RUN_DIR [options]``.

A script for ParaView's own Python (``pvpython``, Debian package ``paraview``; headless with
``xvfb-run -a pvpython ...`` or ``pvpython --force-offscreen-rendering ...``).  It does what the
"ParaView" steps of docs/usage.md#paraview do in the GUI, and writes one PNG:

1. open ``trajectory.xdmf`` (ParaView's default reader for ``.xdmf``, Xdmf3ReaderS), the
   per-species surfaces ``trajectory_shapes.vtm`` and the box ``trajectory_box.xdmf``;
2. show the trajectory as "3D Glyphs": glyph type "Pipeline Connection" (the surfaces),
   glyph table on, indexed by ``species``; orientation mode ``Quaternion`` on ``theta``;
   scaling off (the surfaces are already in units of R);
3. colour by ``u`` component Z (blue: settling, red: moving up), colour bar shown.

It imports nothing from pyrmb (pvpython has its own Python environment).

    pvpython pyrmb/io/paraview_scene.py out/demo -o out/demo/paraview.png --frame -1 \
        --size 1600 1200 --view iso
"""

import argparse
import math
import os

from paraview import simple as pv

#: Camera directions (from the scene towards the camera) and view-up vectors.
VIEWS = {
    "iso": ((1.0, -1.6, 0.9), (0.0, 0.0, 1.0)),
    "side": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
}


def open_run(run_dir):
    """The readers of a run folder: (trajectory, shapes, box or None)."""
    traj = pv.OpenDataFile(os.path.join(run_dir, "trajectory.xdmf"))
    shapes = pv.OpenDataFile(os.path.join(run_dir, "trajectory_shapes.vtm"))
    box_file = os.path.join(run_dir, "trajectory_box.xdmf")
    box = pv.OpenDataFile(box_file) if os.path.exists(box_file) else None
    return traj, shapes, box


def show_bodies(view, traj, shapes):
    """Show the trajectory as oriented, per-species body glyphs coloured by u_z.

    Returns
    -------
    object
        The glyph's display (representation) in the view.
    """
    d = pv.Show(traj, view)
    d.SetRepresentationType("3D Glyphs")
    d.GlyphType = "Pipeline Connection"
    d.GlyphType.Input = shapes
    d.UseGlyphTable = 1
    d.UseCompositeGlyphTable = 1
    d.GlyphTableIndexArray = "species"
    d.Orient = 1
    d.OrientationMode = "Quaternion"
    d.SelectOrientationVectors = "theta"
    d.Scaling = 0
    pv.ColorBy(d, ("POINTS", "u", "Z"))
    lut = pv.GetColorTransferFunction("u")
    lut.ApplyPreset("Cool to Warm", True)
    d.SetScalarBarVisibility(view, True)
    bar = pv.GetScalarBar(lut, view)
    bar.Title = "u_z"
    bar.ComponentTitle = "(simulation units, R per unit time)"
    return d


def render(run_dir, output, frame=-1, size=(1600, 1200), view_name="iso", u_range=None):
    """Write a PNG of one frame of a run.

    Parameters
    ----------
    run_dir : str
        The run folder (with trajectory.xdmf).
    output : str
        The PNG file.
    frame : int
        Index among the listed frames (negative: from the end).
    size : tuple of int
        Width and height in pixels.
    view_name : str
        A key of ``VIEWS``.
    u_range : tuple of float, optional
        (lo, hi) of the colour scale of u_z (default symmetric about 0).
    """
    traj, shapes, box = open_run(run_dir)
    times = traj.TimestepValues  # a float when there is one frame
    times = list(times) if hasattr(times, "__len__") else [times]
    t = times[frame]
    view = pv.CreateView("RenderView")
    view.ViewSize = list(size)
    view.OrientationAxesVisibility = 1
    view.Background = [1.0, 1.0, 1.0]
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:  # older ParaView
        pass
    scene = pv.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = t
    view.ViewTime = t
    d = show_bodies(view, traj, shapes)
    lut = pv.GetColorTransferFunction("u")
    if u_range is None:
        traj.UpdatePipeline(t)
        lo, hi = traj.PointData["u"].GetRange(2)
        m = max(abs(lo), abs(hi)) or 1.0
        u_range = (-m, m)
    lut.RescaleTransferFunction(float(u_range[0]), float(u_range[1]))
    if box is not None:
        b = pv.Show(box, view)
        b.DiffuseColor = [0.1, 0.1, 0.1]
        b.AmbientColor = [0.1, 0.1, 0.1]
        b.LineWidth = 2.0
    bar = pv.GetScalarBar(lut, view)
    bar.TitleColor = bar.LabelColor = [0.0, 0.0, 0.0]
    pv.Render(view)  # the first render resets the camera: set it afterwards
    direction, up = VIEWS[view_name]
    n = math.sqrt(sum(x * x for x in direction))
    view.CameraFocalPoint = [0.0, 0.0, 0.0]
    view.CameraPosition = [x / n for x in direction]
    view.CameraViewUp = list(up)
    view.CameraParallelProjection = 1
    view.ResetCamera(False)
    pv.Render(view)
    pv.SaveScreenshot(output, view, ImageResolution=list(size))
    return d


def main(argv=None):
    """``pvpython pyrmb/io/paraview_scene.py RUN_DIR [options]``: parse the options and render."""
    p = argparse.ArgumentParser(
        prog="pvpython pyrmb/io/paraview_scene.py", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("run", metavar="RUN_DIR", help="run folder with trajectory.xdmf")
    p.add_argument("-o", "--output", default=None, help="PNG file (default RUN_DIR/paraview.png)")
    p.add_argument("--frame", type=int, default=-1, help="frame index (default -1: the last)")
    p.add_argument("--size", type=int, nargs=2, default=(1600, 1200), metavar=("W", "H"))
    p.add_argument("--view", choices=sorted(VIEWS), default="iso")
    p.add_argument(
        "--u-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="colour range of u_z (default symmetric about 0)",
    )
    a = p.parse_args(argv)
    out = a.output or os.path.join(a.run, "paraview.png")
    render(a.run, out, a.frame, tuple(a.size), a.view, a.u_range)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
