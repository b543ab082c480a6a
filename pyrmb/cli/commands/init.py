"""python -m pyrmb init: write an equilibrium initial configuration (text format).

  python -m pyrmb init -rmb_shapes sphere42:125 -rmb_phi 0.3 -rmb_seed 4 -rmb_output out/init
writes out/init/initial.txt (shape x y z qw qx qy qz per line), usable with -rmb_config.
"""

import logging
import os

from pyrmb.bodies.configuration import write_text_configuration
from pyrmb.errors import writing
from pyrmb.dynamics.initial import initial_configuration

_log = logging.getLogger(__name__)


def main(app):
    """``python -m pyrmb init``: the Monte Carlo configuration, written by rank 0.

    Parameters
    ----------
    app : pyrmb.cli.app.App
        The command's options and communicator.

    Returns
    -------
    int
        The exit status, 0.
    """
    conf, L, report = initial_configuration(app.config)
    path = os.path.join(app.config.output, "initial.txt")

    def write():
        with writing(app.config.output):
            os.makedirs(app.config.output, exist_ok=True)
        write_text_configuration(path, conf)

    app.rank0(write)
    _log.info(
        f"# {report}\n# box side L = {L:.10g}; wrote {path} (use it with -rmb_config {path} -rmb_L {L:.10g})"
    )
    return 0
