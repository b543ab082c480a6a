"""Configurations of bodies: reading text and HDF5 files.

Text format, one body a line (``#`` starts a comment):  ``shape x y z qw qx qy qz [fx fy fz tx ty tz]``
(the optional six numbers are an extra force and torque on that body, added to -rmb_force and
-rmb_torque), where shape is a built-in name (sphere42, cube125, cube125h5) or a vertex file path (relative
to the configuration file).  Quaternions are normalised; one whose norm is off by more than
pyrmb.bodies.quaternion.NORM_TOLERANCE is rejected.
"""

from dataclasses import dataclass
import os

import numpy as np

from pyrmb.errors import UserError, read_text, writing
from pyrmb.bodies.quaternion import NORM_TOLERANCE, normalise
from pyrmb.bodies.shapes import load_shape
from pyrmb.option_text import parse_real  # the one rule of numbers in lists and files

__all__ = ["Configuration", "read_configuration", "write_text_configuration", "write_atomically"]


@dataclass(frozen=True, eq=False)
class Configuration:
    """Bodies of one configuration.

    Parameters
    ----------
    shapes : list of pyrmb.bodies.shapes.Shape
        The species.
    species : ndarray of int, shape (M,)
        Species index of each body.
    q : ndarray, shape (M, 3)
        Centres, in units of R.
    theta : ndarray, shape (M, 4)
        Unit quaternions (w, x, y, z).
    L : float
        Box side recorded in the file, in units of R (0 if none: text files, free-space runs).
    loads : ndarray, shape (M, 6), optional
        Extra force and torque per body (None: none).
    where : tuple of str, shape (M,), optional
        Where each body comes from, e.g. ``'cfg.txt:3'`` (None: generated).
    """

    shapes: list
    species: np.ndarray
    q: np.ndarray
    theta: np.ndarray
    L: float = 0.0
    loads: np.ndarray = None
    where: tuple = None

    @property
    def n_bodies(self):
        """Number of bodies M."""
        return len(self.species)


def read_configuration(path, blob_radius=0.0, eta=1.0, frame=-1):
    """Read a text configuration, or a frame of a pyrmb trajectory or a checkpoint.

    Parameters
    ----------
    path : str
        A text file (``shape x y z qw qx qy qz [fx fy fz tx ty tz]`` per line) or ``.h5``/``.hdf5``.
    blob_radius : float
        Blob radius of vertex-file shapes (see :func:`pyrmb.bodies.shapes.load_shape`).
    eta : float
        Viscosity.
    frame : int
        Frame of a trajectory (negative: from the end).

    Returns
    -------
    Configuration
        Quaternions normalised.

    Raises
    ------
    UserError
        Naming the file and line (or body) of a missing, malformed or non-finite value.
    """
    if not path:
        raise UserError("no configuration: give -rmb_config FILE")
    if os.path.isdir(path):
        raise UserError(f"-rmb_config {path}: is a folder, not a configuration file")
    if not os.path.isfile(path):
        raise UserError(f"-rmb_config {path}: file does not exist")
    if path.endswith((".h5", ".hdf5")):
        return _read_h5(path, blob_radius, eta, frame)
    base = os.path.dirname(os.path.abspath(path))
    shapes, index, species, q, theta, loads, lines = [], {}, [], [], [], [], []
    text = read_text(path, "configuration file")
    for lineno, line in enumerate(text.splitlines(), 1):
        words = line.split("#")[0].split()
        if not words:
            continue
        where = f"{path}:{lineno}"
        if len(words) not in (8, 14):
            raise UserError(
                f"{where}: expected 8 fields 'shape x y z qw qx qy qz' (or 14 with "
                f"'fx fy fz tx ty tz'), got {len(words)}"
            )
        nums = []
        for k, w in enumerate(words[1:]):
            try:
                nums.append(parse_real(w))
            except ValueError as exc:
                raise UserError(f"{where}: field {k + 2} ('{_FIELDS[k]}') {exc}") from None
        bad = [k for k, v in enumerate(nums) if not np.isfinite(v)]
        if bad:
            raise UserError(
                f"{where}: field {bad[0] + 2} ('{_FIELDS[bad[0]]}') is "
                f"{words[bad[0] + 1]}, not a finite number"
            )
        norm = np.linalg.norm(nums[3:7])
        if abs(norm - 1.0) > NORM_TOLERANCE:
            raise UserError(
                f"{where}: quaternion ({', '.join(words[4:8])}) has norm {norm:.6g}; "
                f"a unit quaternion is needed (|norm - 1| <= {NORM_TOLERANCE:g})"
            )
        name = words[0]
        if name not in index:
            try:
                shapes.append(load_shape(name, blob_radius, eta, base))
            except UserError as exc:
                raise UserError(f"{where}: {exc}")
            index[name] = len(shapes) - 1
        species.append(index[name])
        q.append(nums[:3])
        theta.append(nums[3:7])
        loads.append(nums[7:] if len(nums) == 13 else [0.0] * 6)
        lines.append(where)
    if not species:
        raise UserError(f"-rmb_config {path}: the configuration has zero bodies")
    loads = np.array(loads)
    return Configuration(
        shapes,
        np.array(species),
        np.array(q),
        normalise(np.array(theta)),
        loads=loads if np.any(loads) else None,
        where=tuple(lines),
    )


#: Names of the numbers of a configuration line (after the shape).
_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "tx", "ty", "tz")


def _read_h5(path, blob_radius, eta, frame):
    """A frame of a pyrmb trajectory, or the state of a checkpoint.

    A checkpoint's shapes come from the trajectory of its run folder.
    """
    import h5py
    from pyrmb import io as rmbio  # h5py only when needed

    try:
        with h5py.File(path, "r", locking=False) as f:
            fmt = f.attrs.get("format", "")
            fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
    except OSError as exc:
        raise UserError(f"-rmb_config {path}: not a readable HDF5 file ({exc})") from None
    if fmt == rmbio.CHECKPOINT_FORMAT:
        folder = os.path.dirname(os.path.abspath(path))
        ck = rmbio.load_checkpoint(folder)
        traj = rmbio.read_trajectory(os.path.join(folder, rmbio.TRAJECTORY_NAME))
        q, theta, species = ck["q"], ck["theta"], ck["species"]
        source = ck["path"]
    else:
        traj = rmbio.read_trajectory(path)
        n = traj.n_frames
        if n == 0:
            raise UserError(f"-rmb_config {path}: the trajectory has no frames")
        k = frame if frame >= 0 else n + frame
        if not 0 <= k < n:
            raise UserError(f"-rmb_frame {frame}: {path} has frames 0..{n - 1}")
        q, theta, species = traj.read("q", k, k + 1)[0], traj.read("theta", k, k + 1)[0], traj.species
        source = f"{path} frame {k}"
    where = tuple(f"{source} body {i}" for i in range(len(species)))
    for name, a in (("q", q), ("theta", theta)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        if bad.size:
            raise UserError(f"{where[bad[0]]}: {name} = {a[bad[0]].tolist()} is not finite")
    shapes = [_shape_from_file(s, eta) for s in traj.shapes]
    L = float(traj.attrs.get("box_L", traj.L))
    if not np.isfinite(L) or L < 0:
        raise UserError(f"{path}: box side L = {L} is not a finite number >= 0")
    return Configuration(
        shapes, np.asarray(species, dtype=int), np.asarray(q), normalise(np.asarray(theta)), L, where=where
    )


def _shape_from_file(s, eta):
    """A Shape from the r_ref and a stored in a trajectory (the built-in one if they match)."""
    from pyrmb.bodies.shapes import BUILTIN_SHAPES, Shape

    if s.name in BUILTIN_SHAPES:
        ref = BUILTIN_SHAPES[s.name](eta)
        if ref.r_ref.shape == s.r_ref.shape and np.allclose(ref.r_ref, s.r_ref) and np.isclose(ref.a, s.a):
            return ref
    circ = float(np.linalg.norm(s.r_ref, axis=1).max()) + float(s.a)
    return Shape(s.name, np.asarray(s.r_ref), float(s.a), float(s.volume), "generic", circ, eta, source="h5")


def write_text_configuration(path, config):
    """Write a configuration in the text format.

    Shapes are written by name if built-in, else by the path of their vertex file.  The file is
    written as PATH.tmp and renamed into place: a failed write never replaces a good file.

    Parameters
    ----------
    path : str
    config : Configuration

    Raises
    ------
    WriteError
        If the file cannot be written.
    """
    lines = ["# shape x y z qw qx qy qz\n"]
    for s, q, t in zip(config.species, config.q, config.theta):
        name = config.shapes[s].name if config.shapes[s].source == "builtin" else config.shapes[s].source
        lines.append(f"{name} " + " ".join(f"{v:.17g}" for v in (*q, *t)) + "\n")
    write_atomically(path, "".join(lines))


def write_atomically(path, text):
    """Write text to PATH.tmp, then rename it to PATH.

    Parameters
    ----------
    path : str
    text : str

    Raises
    ------
    WriteError
        Naming PATH, on failure (the temporary file is removed).
    """
    tmp = f"{path}.tmp"
    with writing(path):
        try:
            with open(tmp, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError:
            if os.path.exists(tmp):
                os.remove(tmp)
            raise
