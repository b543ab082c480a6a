"""python -m pyrmb solve -rmb_config FILE: body velocities of one configuration.

Prints a table, or -rmb_format json ({"U": [[ux,uy,uz,wx,wy,wz], ...], "iterations": n, ...})
or -rmb_format csv (body,shape,ux,uy,uz,wx,wy,wz).
"""

import json
import logging

from pyrmb.bodies.configuration import read_configuration
from pyrmb.dynamics.initial import check_overlaps
from pyrmb.dynamics.system import System

_log = logging.getLogger(__name__)


def main(app):
    """Print the body velocities of the configuration -rmb_config."""
    c = app.config
    conf = read_configuration(c.config, c.blob_radius, c.eta, c.frame)
    system = System.from_config(app.comm, c, conf)
    L = system.box
    check_overlaps(conf, L, c.allow_overlaps)
    system.update()
    U = system.solve()
    info = system.problem.last
    if app.rank == 0:
        if c.format == "json":
            _log.info(
                json.dumps(
                    {
                        "U": U.tolist(),
                        "iterations": int(info["iterations"]),
                        "residual": float(info["residual"]),
                        "mobility": c.mobility,
                        "L": L,
                        "n_bodies": conf.n_bodies,
                        "n_ranks": app.size,
                    }
                )
            )
        elif c.format == "csv":
            _log.info("body,shape,ux,uy,uz,wx,wy,wz")
            for p, row in enumerate(U):
                _log.info(f"{p},{conf.shapes[conf.species[p]].name}," + ",".join(f"{v:.17g}" for v in row))
        else:
            _log.info(
                f"# {conf.n_bodies} bodies, mobility {c.mobility}"
                + (f", L = {L:.6g}" if L else "")
                + f", {info['iterations']} iterations, residual {info['residual']:.3e}, {app.size} ranks"
            )
            _log.info(
                f"# {'body':>5s} {'shape':>10s} "
                + " ".join(f"{h:>14s}" for h in ("ux", "uy", "uz", "wx", "wy", "wz"))
            )
            for p, row in enumerate(U):
                _log.info(
                    f"  {p:5d} {conf.shapes[conf.species[p]].name:>10s} "
                    + " ".join(f"{v:14.7e}" for v in row)
                )
    system.destroy()
    return 0
