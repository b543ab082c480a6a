"""pvpython side of tests/io/test_paraview.py (runs inside ParaView's Python, not pytest's).

pvpython tests/paraview_checks.py dump RUN_DIR OUT.json
    open RUN_DIR/trajectory.xdmf with the reader ParaView picks for it and write, per time
    step, the points and the point arrays it delivers
pvpython tests/paraview_checks.py top RUN_DIR OUT.png W H SCALE
    the body glyphs of docs/usage.md#paraview (pyrmb/io/paraview_scene.py: show_bodies) seen from +z with a
    parallel projection of half-height SCALE centred on the box, nothing else drawn
"""

import json
import os
import sys

from paraview import servermanager as sm
from paraview import simple as pv
from vtk.util.numpy_support import vtk_to_numpy

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "pyrmb"))
import paraview_scene  # noqa: E402


def dump(run, out):
    r = pv.OpenDataFile(os.path.join(run, "trajectory.xdmf"))
    times = r.TimestepValues
    times = list(times) if hasattr(times, "__len__") else [times]
    frames = []
    for t in times:
        r.UpdatePipeline(t)
        d = sm.Fetch(r)
        pd = d.GetPointData()
        frames.append(
            {
                "time": t,
                "n_points": d.GetNumberOfPoints(),
                "n_cells": d.GetNumberOfCells(),
                "points": vtk_to_numpy(d.GetPoints().GetData()).tolist(),
                "arrays": {
                    pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)).tolist()
                    for i in range(pd.GetNumberOfArrays())
                },
            }
        )
    with open(out, "w") as fh:
        json.dump({"reader": r.GetXMLName(), "frames": frames}, fh)


def top(run, out, w, h, scale):
    traj, shapes, _ = paraview_scene.open_run(run)
    view = pv.CreateView("RenderView")
    view.ViewSize = [w, h]
    view.OrientationAxesVisibility = 0
    view.Background = [1.0, 1.0, 1.0]
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    d = paraview_scene.show_bodies(view, traj, shapes)
    d.SetScalarBarVisibility(view, False)
    pv.Render(view)  # the first render resets the camera: set it afterwards
    traj.UpdatePipeline()
    b = traj.GetDataInformation().GetBounds()
    c = [0.5 * (b[0] + b[1]), 0.5 * (b[2] + b[3]), 0.5 * (b[4] + b[5])]
    view.CameraFocalPoint = c
    view.CameraPosition = [c[0], c[1], c[2] + 50.0]
    view.CameraViewUp = [0.0, 1.0, 0.0]
    view.CameraParallelProjection = 1
    view.CameraParallelScale = scale
    pv.Render(view)
    pv.SaveScreenshot(out, view, ImageResolution=[w, h])


if __name__ == "__main__":
    if sys.argv[1] == "dump":
        dump(sys.argv[2], sys.argv[3])
    else:
        top(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), float(sys.argv[6]))
