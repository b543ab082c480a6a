"""The case of a configuration: its box side, volume fraction and name.

What identifies a run's physical system (docs/numerics.md#units): the periodic box side L from
the options (or a recorded configuration), the volume fraction phi of its bodies in that box, and
the case name a restart must match.  Plain values only (no PETSc, no MPI), so the initial
configuration (:mod:`pyrmb.initial`) uses it without the solver stack.
"""

from .errors import UserError
from .packing import box_side as _side_from_phi

__all__ = ["box_side", "volume_fraction", "case_name"]


def box_side(config, shapes, counts, recorded=0.0):
    """The periodic box side of a configuration from the options.

    Parameters
    ----------
    config : pyrmb.options.Config
        ``mobility``, ``L`` and ``phi`` are used.
    shapes : list of pyrmb.shapes.Shape
    counts : sequence of int, (S,)
        Bodies per species.
    recorded : float, optional
        The L recorded in an .h5 configuration (0: none).

    Returns
    -------
    float
        -rmb_L, else (sum_s N_s V_s / phi)^(1/3) from -rmb_phi (docs/numerics.md#units),
        else `recorded`; 0 for free space.

    Raises
    ------
    UserError
        A periodic box with none of the three.
    """
    if config.mobility == "free":
        return 0.0
    if config.L > 0:
        return config.L
    if config.phi > 0:
        return _side_from_phi(shapes, counts, config.phi)
    if recorded > 0:
        return recorded
    raise UserError("-rmb_mobility periodic needs the box: give -rmb_L or -rmb_phi")


def volume_fraction(shapes, species, L):
    """The volume fraction phi = sum over bodies of V / L^3 (docs/numerics.md#units); 0 when L = 0 (free space).

    Parameters
    ----------
    shapes : list of pyrmb.shapes.Shape
    species : sequence of int, (M,)
        The shape index of every body.
    L : float
        Box side (units of R).

    Returns
    -------
    float
    """
    if L <= 0:
        return 0.0
    return sum(shapes[s].volume for s in species) / L**3


def case_name(shapes, counts, L, mobility):
    """The case of a run, ``sphere42:27 L=9.5 mobility=periodic``: what a restart must match.

    Parameters
    ----------
    shapes : list of pyrmb.shapes.Shape
    counts : sequence of int, (S,)
    L : float
        Box side of the configuration.
    mobility : str

    Returns
    -------
    str
    """
    kinds = "+".join(f"{s.name}:{c}" for s, c in zip(shapes, counts))
    return f"{kinds} L={L:.6g} mobility={mobility}"
