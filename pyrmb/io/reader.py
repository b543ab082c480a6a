"""Reading ``trajectory.h5``: the lazy :class:`RecordedTrajectory` view and the run's segments.

The layout is specified in ``docs/formats.md``.  Every reader opens the file read-only without
the HDF5 lock (:func:`pyrmb.io.spec.open_read`), so the analysis can follow a running
simulation.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np

from pyrmb.errors import UserError
from pyrmb.io.spec import (
    FORMAT_VERSION,
    FRAME_FIELDS,
    REQUIRED_ATTRS,
    SEGMENT_FIELDS,
    SHAPE_ATTRS,
    TRAJECTORY_FORMAT,
    TRAJECTORY_NAME,
    decode,
    open_read,
)

__all__ = [
    "RecordedShape",
    "RecordedTrajectory",
    "read_trajectory",
    "read_segments",
    "check_trajectory_file",
    "check_frames",
]

#: The per-body frame datasets: a frame of one of them that holds only zeros was never written
#: (HDF5 reads unwritten chunks as its fill value 0; bodies never all sit at the origin, a
#: quaternion is never 0, and a body under a non-zero force never has U = 0 and Omega = 0 with
#: all the others).
BODY_FIELDS = ("q", "theta", "u", "omega")
#: Largest deviation of |theta| from 1 in a written frame (docs/formats.md: unit quaternions,
#: normalised in double precision before they are written).
UNIT_QUATERNION_TOL = 1e-6
#: Frames read at once by :func:`check_frames` (bounded memory on long runs).
CHECK_BLOCK_FRAMES = 256


def frame_defect(name: str, block: np.ndarray) -> tuple | None:
    """The first frame of a block of ``/frames/<name>`` that cannot be a written frame.

    Parameters
    ----------
    name : str
        The frame dataset (a name of ``FRAME_FIELDS``).
    block : ndarray, shape (k,) + trailing shape of the dataset
        Consecutive frames of it.

    Returns
    -------
    (int, str) or None
        The index in the block and the defect (not finite, all zeros, not a unit quaternion,
        a negative count or residual), or None when every frame can be a written one.
    """
    if block.shape[0] == 0:
        return None
    flat = block.reshape(block.shape[0], -1)
    if flat.dtype.kind == "f":
        bad = ~np.isfinite(flat).all(axis=1)
        if bad.any():
            return int(np.argmax(bad)), "holds a value that is not finite"
    if name in BODY_FIELDS and flat.shape[1]:
        zero = ~flat.any(axis=1)
        if zero.any():
            return int(np.argmax(zero)), "holds only zeros (it was never written)"
    if name == "theta":
        norm = np.linalg.norm(block, axis=-1)
        bad = (np.abs(norm - 1.0) > UNIT_QUATERNION_TOL).any(axis=1)
        if bad.any():
            return int(np.argmax(bad)), "holds an orientation that is not a unit quaternion"
    if name in ("iterations", "residual"):
        bad = flat.min(axis=1) < 0
        if bad.any():
            return int(np.argmax(bad)), "holds a negative value"
    return None


def check_frames(path, stop: int | None = None) -> int:
    """Check that frames ``0:stop`` of a trajectory are readable and were written.

    Every frame dataset is read in blocks of ``CHECK_BLOCK_FRAMES``; each frame must be
    readable, finite, not the fill value of a never-written chunk (:func:`frame_defect`), with
    strictly increasing step numbers and times, and ``/segments`` must be readable.

    Parameters
    ----------
    path : str or Path
        A ``trajectory.h5`` or its run folder.
    stop : int, optional
        The number of leading frames that must be intact (a checkpoint's ``frames_written``);
        None checks them all.

    Returns
    -------
    int
        The number of frames in the file (the shortest frame dataset).

    Raises
    ------
    UserError
        Fewer frames than ``stop``, or a frame or ``/segments`` that cannot be read or was not
        written; the message names the dataset and the frame.
    """
    path = _trajectory_path(path)
    check_trajectory_file(path)
    where = "the file"
    try:
        with open_read(path) as f:
            for name in FRAME_FIELDS:
                if f"frames/{name}" not in f:
                    raise UserError(f"{path}: dataset /frames/{name} is missing")
            fr = f["frames"]
            n = min(fr[k].shape[0] for k in FRAME_FIELDS)
            stop = n if stop is None else int(stop)
            if stop > n:
                raise UserError(f"{path} has {n} frames, {stop} are needed (the checkpoint is newer)")
            last = {}
            for a in range(0, stop, CHECK_BLOCK_FRAMES):
                b = min(stop, a + CHECK_BLOCK_FRAMES)
                for name in FRAME_FIELDS:
                    where = f"/frames/{name} of frames {a}-{b - 1}"
                    block = fr[name][a:b]
                    defect = frame_defect(name, block)
                    if defect is not None:
                        raise UserError(f"{path}: frame {a + defect[0]} of /frames/{name} {defect[1]}")
                    if name in ("step", "time"):
                        seq = np.concatenate([last.get(name, block[:0]), block])
                        back = np.flatnonzero(np.diff(seq) <= 0)
                        if back.size:
                            k = a - len(last.get(name, ())) + int(back[0]) + 1
                            raise UserError(
                                f"{path}: frame {k} of /frames/{name} is not after frame {k - 1} "
                                f"({seq[back[0] + 1]} after {seq[back[0]]}): it was never written"
                            )
                        last[name] = block[-1:]
            if "segments" in f:
                for name in SEGMENT_FIELDS:
                    where = f"/segments/{name}"
                    f["segments"][name][:]
    except UserError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise UserError(f"{path}: {where} cannot be read ({e})") from None
    return n


def check_trajectory_file(path: Path) -> None:
    """Check that ``path`` is a readable pyrmb trajectory file.

    Parameters
    ----------
    path : Path
        The file (not a folder).

    Raises
    ------
    UserError
        The file is missing, not readable HDF5, or its ``format`` attribute is not
        ``TRAJECTORY_FORMAT``.
    """
    if not path.is_file():
        raise UserError(f"{path}: no such trajectory file")
    try:
        with open_read(path) as f:
            fmt = decode(f.attrs.get("format", None))
    except OSError as e:
        raise UserError(f"{path} is not a pyrmb trajectory (not a readable HDF5 file: {e})") from None
    if fmt != TRAJECTORY_FORMAT:
        got = "no format attribute" if fmt is None else f"format = {fmt!r}"
        raise UserError(f"{path} is not a pyrmb trajectory ({got}, expected {TRAJECTORY_FORMAT!r})")


@dataclasses.dataclass(frozen=True, eq=False)
class RecordedShape:
    """One species as recorded in ``/shapes/<name>`` of a trajectory.

    Not the body model :class:`pyrmb.bodies.shapes.Shape`: only what the file keeps of it.

    Attributes
    ----------
    name : str
        Species name (the group's name).
    index : int
        Species index, the value of ``/species`` for its bodies.
    a : float
        Blob radius, in units of R.
    volume : float
        Body volume, in units of R^3.
    U0 : float
        Settling speed of one body alone in the run's box (code units).
    U_St : float
        Settling speed of one body alone in unbounded fluid (code units).
    r_ref : ndarray, shape (n_blobs, 3)
        Blob positions in the body frame, in units of R.
    """

    name: str
    index: int
    a: float
    volume: float
    U0: float
    U_St: float
    r_ref: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class RecordedTrajectory:
    """Read-only view of ``trajectory.h5``.

    Small things (attributes, shapes, species, step, time, iterations, residual) are loaded at
    once; the large per-body arrays ``q, theta, u, omega`` (T, M, k) are read on first access of
    the property (then cached) or in pieces with :meth:`read` (``traj.read("u", 1000, 2000)``),
    which is what the analysis does to stay within memory on long runs.

    Attributes
    ----------
    path : Path
        The trajectory file.
    attrs : dict
        Root attributes, decoded to plain Python (docs/formats.md).
    shapes : tuple of RecordedShape
        The species, in species order.
    species : ndarray of int64, shape (M,)
        Species index of every body.
    step, time : ndarray, shape (T,)
        Step number and time (code units) of every frame.
    iterations : ndarray of int32, shape (T,)
        Solver iterations of the frame's velocities.
    residual : ndarray, shape (T,)
        Final residual norm of that solve.
    """

    path: Path
    attrs: dict
    shapes: tuple
    species: np.ndarray
    step: np.ndarray
    time: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray

    def __repr__(self) -> str:
        return (
            f"RecordedTrajectory({str(self.path)!r}, case={self.attrs.get('case')!r}, "
            f"M={self.n_bodies}, T={self.n_frames})"
        )

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.step.shape[0])

    @property
    def n_bodies(self) -> int:
        """Number of bodies M."""
        return int(self.species.shape[0])

    @property
    def species_names(self) -> list:
        """Names of the species, in species order."""
        return [s.name for s in self.shapes]

    @property
    def L(self) -> float:
        """Side of the periodic box, in units of R (0 for free space)."""
        return float(self.attrs["L"])

    @property
    def U0(self) -> float:
        """Settling speed of the first species alone in the box (code units)."""
        return float(self.attrs["U0"])

    @property
    def case(self) -> str:
        """The run's case name."""
        return str(self.attrs["case"])

    def read(self, name: str, start: int = 0, stop: int | None = None, step: int = 1) -> np.ndarray:
        """Read frames ``start:stop:step`` of ``/frames/<name>``.

        Parameters
        ----------
        name : str
            A frame dataset (``q, theta, u, omega, step, time, iterations, residual``).
        start, stop, step : int
            The slice of frames; ``stop`` None (or beyond the end) means to the last frame.

        Returns
        -------
        ndarray, shape (k,) + trailing shape of the dataset
            The k frames, e.g. (k, M, 3) for ``u``.
        """
        if name not in FRAME_FIELDS:
            raise KeyError(f"no frame dataset {name!r}; have {', '.join(FRAME_FIELDS)}")
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        with open_read(self.path) as f:
            d = f["frames"][name]
            if step == 1:
                return self._checked(name, d[start:stop], np.arange(start, max(start, stop)))
            idx = np.arange(start, stop, step)
            return self._checked(name, d[idx] if idx.size else d[0:0], idx)

    def _checked(self, name: str, block: np.ndarray, indices: np.ndarray) -> np.ndarray:
        """``block`` (frames ``indices`` of ``name``), or UserError if one was never written."""
        defect = frame_defect(name, block)
        if defect is not None:
            raise UserError(
                f"{self.path}: frame {int(indices[defect[0]])} of /frames/{name} {defect[1]}; "
                "the trajectory is damaged"
                + (
                    " (or its last frame is still being written)"
                    if indices[defect[0]] == self.n_frames - 1
                    else ""
                )
            )
        return block

    def read_frames(self, name: str, indices) -> np.ndarray:
        """Read the frames with the given indices of ``/frames/<name>``.

        Parameters
        ----------
        name : str
            A frame dataset.
        indices : array_like of int, shape (k,)
            Increasing frame indices.

        Returns
        -------
        ndarray, shape (k,) + trailing shape of the dataset
        """
        indices = np.asarray(indices, dtype=np.int64)
        with open_read(self.path) as f:
            block = f["frames"][name][indices] if indices.size else f["frames"][name][0:0]
        return self._checked(name, block, indices)

    @functools.cached_property
    def q(self) -> np.ndarray:
        """Body centres, shape (T, M, 3), in units of R."""
        return self.read("q")

    @functools.cached_property
    def theta(self) -> np.ndarray:
        """Body orientations as unit quaternions (w, x, y, z), shape (T, M, 4)."""
        return self.read("theta")

    @functools.cached_property
    def u(self) -> np.ndarray:
        """Body velocities, shape (T, M, 3), code units."""
        return self.read("u")

    @functools.cached_property
    def omega(self) -> np.ndarray:
        """Body angular velocities, shape (T, M, 3), code units."""
        return self.read("omega")


def _trajectory_path(path) -> Path:
    """The trajectory file of ``path``: the file itself, or ``TRAJECTORY_NAME`` in a folder."""
    path = Path(path)
    return path / TRAJECTORY_NAME if path.is_dir() else path


def read_trajectory(path) -> RecordedTrajectory:
    """Open a trajectory as a :class:`RecordedTrajectory`.

    Parameters
    ----------
    path : str or Path
        A ``trajectory.h5`` or a run folder containing one.

    Returns
    -------
    RecordedTrajectory
        The view; its frame count is that of the shortest frame dataset (consistent even after
        a crash in the middle of an append).

    Raises
    ------
    UserError
        The file is missing, unreadable, not a pyrmb trajectory, of a newer format version, or
        lacks a dataset or attribute the format requires (the message names it).
    """
    path = _trajectory_path(path)
    check_trajectory_file(path)
    with open_read(path) as f:
        attrs = {k: decode(v) for k, v in f.attrs.items()}
        version = attrs.get("format_version")
        if version is None or int(version) > FORMAT_VERSION:
            raise UserError(
                f"{path}: format_version {version} is not supported by this pyrmb "
                f"(reads version <= {FORMAT_VERSION})"
            )
        for k in REQUIRED_ATTRS + ("n_bodies", "species_names"):
            if k not in attrs:
                raise UserError(f"{path}: root attribute {k!r} is missing")
        for name in ("species", "shapes") + tuple(f"frames/{n}" for n in FRAME_FIELDS):
            if name not in f:
                raise UserError(f"{path}: dataset /{name} is missing")
        shapes = []
        for i, name in enumerate(attrs["species_names"]):
            if name not in f["shapes"]:
                raise UserError(f"{path}: group /shapes/{name} is missing")
            g = f["shapes"][name]
            for k in SHAPE_ATTRS:
                if k not in g.attrs:
                    raise UserError(f"{path}: attribute {k!r} of /shapes/{name} is missing")
            if "r_ref" not in g:
                raise UserError(f"{path}: dataset /shapes/{name}/r_ref is missing")
            shapes.append(
                RecordedShape(
                    name=name, index=i, r_ref=g["r_ref"][:], **{k: float(g.attrs[k]) for k in SHAPE_ATTRS}
                )
            )
        fr = f["frames"]
        n = min(fr[k].shape[0] for k in FRAME_FIELDS)  # consistent even after a crash mid-append
        species = f["species"][:].astype(np.int64)
        if species.shape[0] != int(attrs["n_bodies"]):
            raise UserError(
                f"{path}: /species has {species.shape[0]} entries, n_bodies = {attrs['n_bodies']}"
            )
        traj = RecordedTrajectory(
            path=path,
            attrs=attrs,
            shapes=tuple(shapes),
            species=species,
            step=fr["step"][:n],
            time=fr["time"][:n],
            iterations=fr["iterations"][:n],
            residual=fr["residual"][:n],
        )
    for name in ("step", "time", "iterations", "residual"):
        values = getattr(traj, name)
        defect = frame_defect(name, values)
        if defect is None and name in ("step", "time"):
            back = np.flatnonzero(np.diff(values) <= 0)
            defect = (int(back[0]) + 1, "is not after the frame before it") if back.size else None
        if defect is not None:
            raise UserError(
                f"{path}: frame {defect[0]} of /frames/{name} {defect[1]}; the trajectory is damaged"
            )
    return traj


def read_segments(path) -> list:
    """The segments of a run: its fresh start and every restart.

    Parameters
    ----------
    path : str or Path
        A ``trajectory.h5`` or its run folder.

    Returns
    -------
    list of dict
        One dict per segment with ``step`` (int), ``time`` (float, code units), ``frame`` (index
        of its first frame), ``options`` (the options string) and ``changed`` ({flag: [old,
        new]} against the checkpoint it continues).  A trajectory written before segments were
        recorded is one segment from step 0.
    """
    path = _trajectory_path(path)
    check_trajectory_file(path)
    with open_read(path) as f:
        if "segments" not in f:
            return [dict(step=0, time=0.0, frame=0, options=decode(f.attrs.get("options", "")), changed={})]
        g = f["segments"]
        cols = {k: g[k][:] for k in SEGMENT_FIELDS}
    rows = []
    for i in range(len(cols["step"])):
        opts, changed = (decode(cols[k][i]) for k in ("options", "changed"))
        rows.append(
            dict(
                step=int(cols["step"][i]),
                time=float(cols["time"][i]),
                frame=int(cols["frame"][i]),
                options=opts,
                changed=json.loads(changed),
            )
        )
    return rows
