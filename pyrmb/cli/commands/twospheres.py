"""Two spheres settling in unbounded fluid (paper, section "Sedimentation of two spheres").

U/U0 against r/R for horizontal and vertical lines of centres, next to the exact two-sphere values
and Batchelor's far field (docs/validation.md#two-spheres).  Writes twospheres.csv and
twospheres.png.
"""

import dataclasses
import logging
import os

import numpy as np

from pyrmb.bodies.configuration import Configuration, write_atomically
from pyrmb.errors import UserError, writing
from pyrmb.options import OPTIONS
from pyrmb.reference_values import TWO_SPHERES_EXACT
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.system import System, reference_speeds

_log = logging.getLogger(__name__)

#: Separations r/R (centre distance) at which the pair is solved.
SEPARATIONS = (2.01, 2.1, 2.5, 3.0, 4.0, 6.0, 10.0)
#: Exact U/U0 of rigid sphere pairs, {orientation: {r/R: U/U0}} (docs/validation.md#two-spheres).
EXACT = TWO_SPHERES_EXACT
DEFAULT_OUTPUT = "out/twospheres"


def far_field(r, orientation):
    """Batchelor (1972): vertical 1 + 3/(2r) - 1/r^3, horizontal 1 + 3/(4r) + 1/(2r^3)."""
    if orientation == "vertical":
        return 1 + 1.5 / r - 1 / r**3
    return 1 + 0.75 / r + 0.5 / r**3


def pair_velocities(comm, config, shape, r, orientation):
    """Velocities of a sphere pair at centre distance r.

    (mean speed of the pair along the force, Omega_y of body 0 (sign for a downward force),
    iterations) for centre distance r, under the vertical force -rmb_force on each sphere.
    """
    axis = 2 if orientation == "vertical" else 0
    q = np.zeros((2, 3))
    q[0, axis], q[1, axis] = -0.5 * r, 0.5 * r
    theta = np.tile([1.0, 0, 0, 0], (2, 1))
    system = System(comm, config, Configuration([shape], np.zeros(2, int), q, theta), 0.0)
    lay = system.layout
    problem = system.update()
    F = np.zeros((2, 6))
    F[:, :3] = config.force
    down = -np.sign(config.force[2])
    U = lay.allgather_bodies(problem.solve(lay.local(F)))
    its = problem.last["iterations"]
    system.destroy()
    return -down * U[:, 2].mean(), down * U[0, 4], its  # speed along F; Omega_y as if F were down


def compute(comm, config, separations=SEPARATIONS):
    """The two-sphere table: U/U0 and Omega_y/U0 for both lines of centres at every separation.

    Parameters
    ----------
    comm : mpi4py.MPI.Comm
        The communicator of the solves.
    config : pyrmb.options.Config
        The options; -rmb_force must be vertical and non-zero.
    separations : sequence of float
        Centre distances r/R.

    Returns
    -------
    list of tuple
        (orientation, r, U/U0, far field, exact or NaN, Omega_y/U0, iterations) per case.
    """
    config = dataclasses.replace(config, mobility="free")
    fx, fy, fz = config.force
    if fx != 0 or fy != 0 or fz == 0:
        raise UserError(
            f"-rmb_force {fx:g},{fy:g},{fz:g}: twospheres needs a vertical non-zero "
            "force (its lines of centres are vertical and horizontal)"
        )
    shape = load_shape("sphere42", eta=config.eta)
    U0 = reference_speeds(config, [shape], 0.0)[0][0]
    rows = []
    for orientation in ("horizontal", "vertical"):
        for r in separations:
            Uz, wy, its = pair_velocities(comm, config, shape, r, orientation)
            rows.append(
                (
                    orientation,
                    r,
                    Uz / U0,
                    far_field(r, orientation),
                    EXACT[orientation].get(r, np.nan),
                    wy / U0,
                    its,
                )
            )
    return U0, rows


def main(app):
    """Write twospheres.csv and twospheres.png."""
    c = app.config
    out = c.output if c.output != _default("output") else DEFAULT_OUTPUT
    U0, rows = compute(app.comm, c)
    _log.info(
        f"# Two sphere42 bodies settling in free space (f = {abs(c.force[2]):g} each), U0 = {U0:.7g} "
        "(isolated sphere)"
    )
    _log.info(
        f"# {'orientation':>11s} {'r/R':>6s} {'U/U0':>10s} {'far field':>10s} {'exact':>10s} "
        f"{'Omega_y R/U0':>13s} {'its':>4s}"
    )
    for o, r, u, ff, ex, w, its in rows:
        _log.info(f"  {o:>11s} {r:6.2f} {u:10.6f} {ff:10.6f} {ex:10.6f} {w:13.6f} {its:4d}")
    csv, png = os.path.join(out, "twospheres.csv"), os.path.join(out, "twospheres.png")

    def write():
        with writing(out):
            os.makedirs(out, exist_ok=True)
        write_atomically(
            csv,
            "orientation,r_over_R,U_over_U0,batchelor_far_field,exact,Omega_y_R_over_U0,"
            "iterations\n" + "".join(",".join(str(v) for v in row) + "\n" for row in rows),
        )
        if c.plots:
            with writing(png):
                _plot(rows, png)

    app.rank0(write)
    _log.info(f"# wrote {csv}" + (f" and {png}" if c.plots else ""))
    return 0


def _default(name):
    return next(o.default for o in OPTIONS if o.name == name)


def _plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    rr = np.linspace(2.0, 10.5, 200)
    for o, mk, col in (("horizontal", "o", "C0"), ("vertical", "s", "C1")):
        sel = [row for row in rows if row[0] == o]
        ax.plot([s[1] for s in sel], [s[2] for s in sel], mk, color=col, label=f"pyrmb sphere42, {o}")
        ax.plot(rr, far_field(rr, o), "--", color=col, lw=1, label=f"Batchelor far field, {o}")
        ex = sorted(EXACT[o].items())
        ax.plot(
            [e[0] for e in ex],
            [e[1] for e in ex],
            "x",
            color="k",
            ms=7,
            label="exact two-sphere" if o == "horizontal" else None,
        )
    ax.set_xlabel("r / R")
    ax.set_ylabel("U_sed / U_0")
    ax.set_title("Two spheres settling in unbounded fluid")
    ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = f"{path}.tmp"  # renamed into place: never a half-written PNG
    try:
        fig.savefig(tmp, dpi=120, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.remove(tmp)
