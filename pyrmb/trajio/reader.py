"""Reading ``trajectory.h5``: the lazy :class:`Trajectory` view and the run's segments.

The layout is specified in ``docs/formats.md``.  Every reader opens the file read-only without
the HDF5 lock (:func:`pyrmb.trajio.spec.open_read`), so the analysis can follow a running
simulation.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np

from pyrmb.errors import UserError
from pyrmb.trajio.spec import (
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

__all__ = ["RecordedShape", "Trajectory", "read_trajectory", "read_segments", "check_trajectory_file"]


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

    Not the body model :class:`pyrmb.shapes.Shape`: only what the file keeps of it.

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
class Trajectory:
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
            f"Trajectory({str(self.path)!r}, case={self.attrs.get('case')!r}, "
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
                return d[start:stop]
            idx = np.arange(start, stop, step)
            return d[idx] if idx.size else d[0:0]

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
            return f["frames"][name][indices] if indices.size else f["frames"][name][0:0]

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


def read_trajectory(path) -> Trajectory:
    """Open a trajectory as a :class:`Trajectory`.

    Parameters
    ----------
    path : str or Path
        A ``trajectory.h5`` or a run folder containing one.

    Returns
    -------
    Trajectory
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
        traj = Trajectory(
            path=path,
            attrs=attrs,
            shapes=tuple(shapes),
            species=species,
            step=fr["step"][:n],
            time=fr["time"][:n],
            iterations=fr["iterations"][:n],
            residual=fr["residual"][:n],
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
