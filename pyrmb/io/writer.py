"""Writing ``trajectory.h5``: the append-only :class:`TrajectoryWriter` and its restart.

The layout is specified in ``docs/formats.md``.  Rank 0 writes; the run driver hands it plain
numpy arrays of all M bodies in global body order.  Every flush also refreshes the ParaView
companion files (:func:`pyrmb.io.xdmf.write_xdmf`).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import h5py
import numpy as np

from pyrmb.errors import UserError, writing
from pyrmb.io.reader import check_frames, check_trajectory_file
from pyrmb.io.spec import (
    FORMAT_VERSION,
    FRAME_CONVENTION,
    FRAME_FIELDS,
    REQUIRED_ATTRS,
    SEGMENT_FIELDS,
    SHAPE_ATTRS,
    SHAPE_KEYS,
    TRAJECTORY_FORMAT,
    attr_value,
    open_read,
)
from pyrmb.io.xdmf import write_xdmf

__all__ = ["TrajectoryWriter", "check_continuable"]

#: Target bytes of one chunk of a frame dataset (docs/formats.md: chunked along the frames).
CHUNK_BYTES = 256 * 1024
#: Largest number of frames in one chunk.
MAX_CHUNK_FRAMES = 4096


def _chunk_frames(itemsize_per_frame: int) -> int:
    """Frames per chunk of a frame dataset.

    Parameters
    ----------
    itemsize_per_frame : int
        Bytes of one frame of the dataset.

    Returns
    -------
    int
        About ``CHUNK_BYTES`` per chunk, at least 1 and at most ``MAX_CHUNK_FRAMES`` frames.
    """
    return int(min(MAX_CHUNK_FRAMES, max(1, CHUNK_BYTES // max(1, itemsize_per_frame))))


_TRUNCATED = re.compile(r"truncated file: eof = (\d+), sblock->base_addr = \d+, stored_eof = (\d+)")


def _extend_truncated(path: Path) -> None:
    """Extend a trajectory that a failed write left shorter than its recorded end.

    A write that failed for want of space (full disk) can leave the file shorter than the end
    its superblock records, and HDF5 then refuses to open it.  The missing tail only held space
    allocated for frames that were never written (a checkpoint's frames were flushed before it),
    so the file is extended with zeros to the recorded end; the restart truncates to the
    checkpoint's frames.

    Parameters
    ----------
    path : Path
        The trajectory file; left as it is when it opens or fails for another reason.
    """
    try:
        open_read(path).close()
    except OSError as e:
        m = _TRUNCATED.search(str(e))
        if m and int(m.group(2)) > int(m.group(1)) == path.stat().st_size:
            with writing(path):
                os.truncate(path, int(m.group(2)))


def check_continuable(path, frames: int, step: int) -> None:
    """Check that a restart from a checkpoint can append to a trajectory, changing nothing if not.

    The checkpoint's ``frames_written`` leading frames must be intact (:func:`check_frames`:
    readable, finite, written, in increasing steps) and the last of them no later than the
    checkpoint's step.  A file that a full disk left shorter than its recorded end is extended
    with zeros first (:func:`_extend_truncated`, what :meth:`TrajectoryWriter.reopen` does): if
    the frames the restart keeps then do not hold up, it is cut back to its old length, so the
    file is left byte for byte as it was.

    Parameters
    ----------
    path : str or Path
        The trajectory file.
    frames : int
        The frames the restart keeps (the checkpoint's ``frames_written``).
    step : int
        The checkpoint's step.

    Raises
    ------
    UserError
        The trajectory is missing, unreadable, shorter than ``frames``, or one of those frames
        is damaged or after the checkpoint; the message names the frame.
    """
    path = Path(path)
    size = path.stat().st_size if path.is_file() else None
    _extend_truncated(path)
    try:
        check_frames(path, frames)
        if frames > 0:
            with open_read(path) as f:
                last = int(f["frames/step"][frames - 1])
            if last > step:
                raise UserError(
                    f"{path}: frame {frames - 1} is at step {last}, after the checkpoint's step {step}"
                )
    except BaseException:
        if size is not None and path.stat().st_size != size:
            with writing(path):
                os.truncate(path, size)
        raise


class TrajectoryWriter:
    """Append-only writer of ``trajectory.h5`` (and its ``.xdmf`` companion).

    Parameters
    ----------
    path : str or Path
        The trajectory file (conventionally ``RUN_DIR/trajectory.h5``); an existing file is an
        error (use :meth:`reopen` to continue one).
    attrs : dict
        Root attributes, see ``docs/formats.md``; every key of ``REQUIRED_ATTRS`` must be given.
    shapes : list of dict
        One dict per species, in species order, with keys ``name, a, volume, U0, U_St, r_ref``
        (``r_ref`` of shape (n_blobs, 3), in units of R).
    species : array of int, shape (M,)
        Species index of every body.

    Raises
    ------
    UserError
        ``path`` exists already.
    ValueError
        A missing attribute or shape key, or species out of range of ``shapes``.

    Notes
    -----
    Call :meth:`append` once per frame, :meth:`flush` whenever the data on disk should be made
    consistent (the XDMF file is refreshed then), :meth:`close` at the end.
    """

    def __init__(self, path, attrs: dict, shapes: list, species):
        path = Path(path)
        if path.exists():
            raise UserError(f"trajectory {path} exists already (continue it with -rmb_restart)")
        species = np.asarray(species)
        if species.ndim != 1 or species.size == 0 or species.dtype.kind not in "iu":
            raise ValueError("species must be a non-empty 1-d integer array")
        missing = [k for k in REQUIRED_ATTRS if k not in attrs]
        if missing:
            raise ValueError(f"TrajectoryWriter: missing root attribute(s) {', '.join(missing)}")
        if not shapes:
            raise ValueError("TrajectoryWriter: shapes is empty")
        for i, s in enumerate(shapes):
            miss = [k for k in SHAPE_KEYS if k not in s]
            if miss:
                raise ValueError(f"TrajectoryWriter: shape {i} lacks {', '.join(miss)}")
        if species.min() < 0 or species.max() >= len(shapes):
            raise ValueError("species index out of range of shapes")
        m = species.size
        if "n_bodies" in attrs and int(attrs["n_bodies"]) != m:
            raise ValueError(f"n_bodies = {attrs['n_bodies']} but species has {m} entries")

        path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(path, "w")
        try:
            f.attrs["format"] = TRAJECTORY_FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["frame"] = FRAME_CONVENTION
            for k, v in attrs.items():
                if k in ("format", "format_version"):
                    continue
                try:
                    f.attrs[k] = attr_value(v)
                except (TypeError, ValueError) as e:
                    raise ValueError(
                        f"TrajectoryWriter: attribute {k!r} = {v!r} cannot be stored ({e})"
                    ) from None
            f.attrs["n_bodies"] = m
            f.attrs["species_names"] = attr_value([str(s["name"]) for s in shapes])
            g = f.create_group("shapes")
            for i, s in enumerate(shapes):
                sg = g.create_group(str(s["name"]))
                for k in SHAPE_ATTRS:
                    sg.attrs[k] = float(s[k])
                sg.attrs["index"] = i
                sg.create_dataset("r_ref", data=np.asarray(s["r_ref"], dtype=np.float64).reshape(-1, 3))
            f.create_dataset("species", data=species.astype(np.int32))
            fr = f.create_group("frames")
            for name, (tail, dtype) in FRAME_FIELDS.items():
                shp = tail(m)
                nbytes = int(np.prod(shp, dtype=np.int64)) * np.dtype(dtype).itemsize
                fr.create_dataset(
                    name,
                    shape=(0,) + shp,
                    maxshape=(None,) + shp,
                    dtype=dtype,
                    chunks=(_chunk_frames(nbytes),) + shp,
                )
            f.flush()
        except BaseException:
            f.close()
            path.unlink(missing_ok=True)
            raise
        self._init_open(path, f)
        self._xdmf_frames = -1
        self.flush()

    def _init_open(self, path: Path, f: h5py.File) -> None:
        self.path = path
        self._f = f
        # the frame datasets stay open: closing a handle flushes its chunks, and after a failed
        # write (full disk) HDF5 can crash there; a flush of the file raises the error instead
        self._frames = {name: f["frames"][name] for name in FRAME_FIELDS}
        self.n_bodies = int(f.attrs["n_bodies"])
        self.n_frames = int(f["frames/step"].shape[0])

    @classmethod
    def reopen(cls, path, truncate_to_frames: int | None = None) -> "TrajectoryWriter":
        """Open an existing trajectory for appending, dropping frames beyond ``truncate_to_frames``.

        After a restart from a checkpoint written when the trajectory had n frames, call
        ``reopen(path, truncate_to_frames=n)``: frames written after that checkpoint are removed
        so the continued run appends exactly where the checkpoint left off.

        Parameters
        ----------
        path : str or Path
            The trajectory file.
        truncate_to_frames : int, optional
            Number of frames to keep; None keeps them all (cut to the shortest frame dataset
            after a crash in the middle of an append).

        Returns
        -------
        TrajectoryWriter
            The writer, positioned after the kept frames.

        Raises
        ------
        UserError
            Not a pyrmb trajectory, a frame dataset missing, or fewer frames than
            ``truncate_to_frames`` (the checkpoint is newer than the trajectory).
        """
        path = Path(path)
        _extend_truncated(path)
        check_trajectory_file(path)
        f = h5py.File(path, "r+")
        try:
            n = int(f["frames/step"].shape[0])
            for name in FRAME_FIELDS:
                if name not in f["frames"]:
                    raise UserError(f"{path}: dataset /frames/{name} is missing")
                if f["frames"][name].shape[0] != n:
                    # a crash between the resizes of one append: cut to the shortest
                    n = min(n, f["frames"][name].shape[0])
            if truncate_to_frames is not None:
                k = int(truncate_to_frames)
                if k < 0 or k > n:
                    raise UserError(
                        f"{path} has {n} frames, cannot continue after frame {k} "
                        "(the checkpoint is newer than the trajectory)"
                    )
                n = k
            for name in FRAME_FIELDS:
                f["frames"][name].resize(n, axis=0)
            f.flush()
        except BaseException:
            f.close()
            raise
        self = cls.__new__(cls)
        self._init_open(path, f)
        self._xdmf_frames = -1
        self.flush()
        return self

    def add_segment(self, step, time, options, changed=None) -> None:
        """Record that a run segment starts at ``step``/``time``.

        Segments at or after ``step`` (from an earlier attempt to continue the same checkpoint)
        are replaced.

        Parameters
        ----------
        step : int
            First step of the segment.
        time : float
            Its time (code units).
        options : str
            The options string of the segment.
        changed : dict, optional
            {flag: [old, new]} against the checkpoint it continues; None or {} for a fresh start.
        """
        g = self._f.require_group("segments")
        if "step" not in g:
            for name, dtype in SEGMENT_FIELDS.items():
                g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype)
        keep = int(np.searchsorted(g["step"][:], step, side="left"))
        row = dict(
            step=step,
            time=time,
            frame=self.n_frames,
            options=options,
            changed=json.dumps(changed or {}, sort_keys=True),
        )
        for name in SEGMENT_FIELDS:
            g[name].resize(keep + 1, axis=0)
            g[name][keep] = row[name]
        self._f.flush()

    def append(self, step, time, q, theta, u, omega, iterations, residual) -> None:
        """Append one frame.

        Parameters
        ----------
        step : int
            Step number.
        time : float
            Time (code units).
        q : array_like, shape (M, 3)
            Body centres, in units of R, in global body order.
        theta : array_like, shape (M, 4)
            Unit quaternions (w, x, y, z).
        u, omega : array_like, shape (M, 3)
            Body velocities and angular velocities (code units).
        iterations : int
            Solver iterations of these velocities.
        residual : float
            Final residual norm of that solve.
        """
        self.extend(
            np.asarray(step)[None],
            np.asarray(time)[None],
            np.asarray(q)[None],
            np.asarray(theta)[None],
            np.asarray(u)[None],
            np.asarray(omega)[None],
            np.asarray(iterations)[None],
            np.asarray(residual)[None],
        )

    def extend(self, step, time, q, theta, u, omega, iterations, residual) -> None:
        """Append k frames at once.

        Parameters
        ----------
        step, time, iterations, residual : array_like, shape (k,)
            As in :meth:`append`, one per frame.
        q, u, omega : array_like, shape (k, M, 3)
            As in :meth:`append`.
        theta : array_like, shape (k, M, 4)
            As in :meth:`append`.

        Raises
        ------
        RuntimeError
            The writer is closed.
        ValueError
            An argument of the wrong shape.
        """
        if self._f is None:
            raise RuntimeError("TrajectoryWriter is closed")
        m = self.n_bodies
        given = dict(
            step=step, time=time, q=q, theta=theta, u=u, omega=omega, iterations=iterations, residual=residual
        )
        values = {name: np.asarray(given[name], dtype=dtype) for name, (_, dtype) in FRAME_FIELDS.items()}
        k = values["step"].shape[0] if values["step"].ndim == 1 else -1
        for name, (tail, _) in FRAME_FIELDS.items():
            if values[name].shape != (k,) + tail(m):
                raise ValueError(f"append: {name} has shape {values[name].shape[1:]}, expected {tail(m)}")
        n = self.n_frames
        for name in FRAME_FIELDS:
            d = self._frames[name]
            d.resize(n + k, axis=0)
            d[n : n + k] = values[name]
        self.n_frames = n + k

    def flush(self) -> None:
        """Flush the HDF5 file to disk and refresh the XDMF companion."""
        if self._f is None:
            return
        self._f.flush()
        if self._xdmf_frames != self.n_frames:
            write_xdmf(self.path, _file=self._f)
            self._xdmf_frames = self.n_frames

    def close(self) -> None:
        """Flush and close the file (a second call does nothing)."""
        if self._f is None:
            return
        self.flush()
        self._frames = None
        self._f.close()
        self._f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
