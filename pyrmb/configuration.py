"""Configurations of bodies: reading text and HDF5 files.

Text format, one body a line (``#`` starts a comment):  ``shape x y z qw qx qy qz``
where shape is a built-in name (sphere42, cube125, cube125h5) or a vertex file path (relative
to the configuration file).  Quaternions are normalised; one whose norm is off by more than
pyrmb.quaternion.NORM_TOLERANCE is rejected.
"""
from dataclasses import dataclass
import os

import numpy as np

from .errors import UserError
from .quaternion import NORM_TOLERANCE, normalise
from .shapes import load_shape

__all__ = ["Configuration", "read_configuration", "write_text_configuration"]


@dataclass(frozen=True, eq=False)
class Configuration:
    """shapes: list of Shape; species (M,) int; q (M,3); theta (M,4) unit (w,x,y,z)."""
    shapes: list
    species: np.ndarray
    q: np.ndarray
    theta: np.ndarray

    @property
    def n_bodies(self):
        return len(self.species)


def read_configuration(path, blob_radius=0.0, eta=1.0, frame=-1):
    """Read a text configuration or the frame of a pyrmb .h5 trajectory/checkpoint."""
    if not path:
        raise UserError("no configuration: give -rmb_config FILE")
    if not os.path.isfile(path):
        raise UserError(f"-rmb_config {path}: file does not exist")
    if path.endswith((".h5", ".hdf5")):
        return _read_h5(path, blob_radius, eta, frame)
    base = os.path.dirname(os.path.abspath(path))
    shapes, index, species, q, theta = [], {}, [], [], []
    with open(path) as fh:
        for lineno, line in enumerate(fh, 1):
            words = line.split("#")[0].split()
            if not words:
                continue
            where = f"{path}:{lineno}"
            if len(words) != 8:
                raise UserError(f"{where}: expected 8 fields 'shape x y z qw qx qy qz', got {len(words)}")
            try:
                nums = [float(w) for w in words[1:]]
            except ValueError as exc:
                raise UserError(f"{where}: {exc}")
            if not np.all(np.isfinite(nums)):
                raise UserError(f"{where}: non-finite number")
            norm = np.linalg.norm(nums[3:])
            if abs(norm - 1.0) > NORM_TOLERANCE:
                raise UserError(f"{where}: quaternion ({', '.join(words[4:])}) has norm {norm:.6g}; "
                                f"a unit quaternion is needed (|norm - 1| <= {NORM_TOLERANCE:g})")
            name = words[0]
            if name not in index:
                try:
                    shapes.append(load_shape(name, blob_radius, eta, base))
                except UserError as exc:
                    raise UserError(f"{where}: {exc}")
                index[name] = len(shapes) - 1
            species.append(index[name])
            q.append(nums[:3])
            theta.append(nums[3:])
    if not species:
        raise UserError(f"-rmb_config {path}: the configuration has zero bodies")
    return Configuration(shapes, np.array(species), np.array(q), normalise(np.array(theta)))


def _read_h5(path, blob_radius, eta, frame):
    from . import trajio  # h5py only when needed
    return trajio.read_configuration(path, frame=frame, eta=eta)


def write_text_configuration(path, config):
    """Write the text format (names of built-in shapes, or vertex-file paths)."""
    with open(path, "w") as fh:
        fh.write("# shape x y z qw qx qy qz\n")
        for s, q, t in zip(config.species, config.q, config.theta):
            name = config.shapes[s].name if config.shapes[s].source == "builtin" else config.shapes[s].source
            fh.write(f"{name} " + " ".join(f"{v:.17g}" for v in (*q, *t)) + "\n")
