"""The README's main job: a small periodic sedimentation run (runs/demo.opts) and its plots.

Output in -rmb_output (default out/demo): trajectory.h5, checkpoint.h5, the ParaView files
(trajectory.xdmf, trajectory_shapes.vtm, trajectory_box.xdmf) and the analysis (tables, figures,
the overview page and a snapshot of the last frame).  An existing demo output folder is replaced.
"""
import os
import shutil

from petsc4py import PETSc

from ..options import read_config
from ..presets import read_preset, run_definition
from . import run

DEMO_OPTIONS = run_definition("demo")   # runs/demo.opts, shipped as package data


def main(app):
    opts = PETSc.Options()
    if not opts.hasName("rmb_output"):
        opts.setValue("rmb_output", "out/demo")
    # runs/demo.opts below whatever the command line says (command line wins)
    for key, value in read_preset(DEMO_OPTIONS):
        if not opts.hasName(key):
            opts.setValue(key, value)
    app.config = read_config(opts.getAll())
    out = app.config.output
    if app.rank == 0 and os.path.isdir(out) and not app.config.restart:
        shutil.rmtree(out)
    app.comm.Barrier()
    run.main(app)
    if app.rank == 0 and app.config.plots:
        from ..analysis import cli
        print(f"# analysis of {out}", flush=True)
        cli.main_analyze([out, "-o", os.path.join(out, "analysis")])
        # the paper's figures, the overview page and a picture of the last frame
        cli.main_plot([out, "-o", os.path.join(out, "analysis"), "--figure", "all", "--figure", "snapshot"])
    return 0
