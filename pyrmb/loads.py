"""The external loads of the options: -rmb_force (per body or per blob) and -rmb_torque.

docs/reproduction.md#which-reading-of-psi0-b-and-f says which reading of the force the paper's
runs take.
"""

import numpy as np

__all__ = ["body_force", "external_loads"]


def body_force(config, shape):
    """The external force (3,) on one body of `shape`.

    External force (3,) on one body of `shape`: -rmb_force, times the blob count of the shape
    when -rmb_force_per is 'blob' (docs/reproduction.md#which-reading-of-psi0-b-and-f).
    """
    F = np.asarray(config.force, dtype=float)
    return F * len(shape.r_ref) if config.force_per == "blob" else F


def external_loads(config, n, extra=None, shapes=None, species=None):
    """Force and torque per body, (n, 6), from the options.

    Force and torque per body, (n, 6): -rmb_force (per body, or per blob with -rmb_force_per
    blob, which needs `shapes` and `species` (n,)) and -rmb_torque, plus per-body extra loads.
    """
    F = np.zeros((n, 6))
    if config.force_per == "blob":
        if shapes is None or species is None:
            raise ValueError("-rmb_force_per blob needs the shapes and species of the bodies")
        F[:, :3] = np.array([body_force(config, s) for s in shapes])[np.asarray(species)]
    else:
        F[:, :3] = config.force
    F[:, 3:] = config.torque
    if extra is not None:
        F += extra
    return F
