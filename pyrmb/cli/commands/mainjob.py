"""The README's main job: a small periodic sedimentation run (runs/demo.opts) and its plots.

Output in -rmb_output (default out/demo): trajectory.h5, checkpoint.h5, the ParaView files
(trajectory.xdmf, trajectory_shapes.vtm, trajectory_box.xdmf) and the analysis (tables, figures,
the overview page and a snapshot of the last frame).  An existing demo output folder is replaced.
"""

import dataclasses
import logging
import os
import shutil

from pyrmb.cli.commands import run

_log = logging.getLogger(__name__)

#: Output folder of the main job unless -rmb_output is given.
DEMO_OUTPUT = "out/demo"


def main(app):
    """Run runs/demo.opts (put before the command line by ``pyrmb.__main__``), then analyse it."""
    if "rmb_output" not in app.options:
        app.config = dataclasses.replace(app.config, output=DEMO_OUTPUT)
    out = app.config.output
    if app.rank == 0 and os.path.isdir(out) and not app.config.restart:
        shutil.rmtree(out)
    app.comm.Barrier()
    run.main(app)
    if app.rank == 0 and app.config.plots:
        from pyrmb.analysis import cli

        _log.info(f"# analysis of {out}")
        cli.main_analyze([out, "-o", os.path.join(out, "analysis")])
        # the paper's figures, the overview page and a picture of the last frame
        cli.main_plot([out, "-o", os.path.join(out, "analysis"), "--figure", "all", "--figure", "snapshot"])
    return 0
