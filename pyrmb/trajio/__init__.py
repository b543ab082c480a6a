"""Trajectory and checkpoint files of one run (serial h5py, rank 0 only).

The layout is specified in ``docs/formats.md``.  This package never imports petsc4py or mpi4py:
the run driver gathers the body state on rank 0 and hands plain numpy arrays to it, and the
analysis reads the same files without PETSc.  ``from pyrmb import trajio; trajio.X`` reaches
every public name of its modules:

``spec``
    format tags, file names, the attribute and dataset lists of docs/formats.md.
``writer``
    ``TrajectoryWriter(path, attrs, shapes, species)``: create ``trajectory.h5``;
    ``append(...)``, ``flush()``, ``close()``; ``TrajectoryWriter.reopen(path,
    truncate_to_frames=n)`` continues after a restart; ``add_segment(...)`` records a fresh
    start or a restart with the options it changed.
``reader``
    ``read_trajectory(path)`` -> ``Trajectory``, a lazy, read-only view whose species are
    ``RecordedShape``; ``read_segments(path)``.
``checkpoint``
    ``write_checkpoint(folder, state)`` / ``load_checkpoint(folder)``: atomic checkpoints with
    the previous one kept as a fallback.
``guard``
    ``run_files(folder)`` (the "holds a run already" guard) and ``set_aside(folder, names)``.

``write_xdmf(h5path)`` (re)writes the XDMF 3 companion so ParaView opens the trajectory; it
lives in :mod:`pyrmb.xdmf` and is re-exported here.
"""

from pyrmb.trajio.checkpoint import load_checkpoint, write_checkpoint
from pyrmb.trajio.guard import PARTIAL, RUN_FILE_PREFIXES, run_files, set_aside
from pyrmb.trajio.reader import RecordedShape, Trajectory, check_frames, read_segments, read_trajectory
from pyrmb.trajio.spec import (
    CHECKPOINT_ATTRS,
    CHECKPOINT_DATASETS,
    CHECKPOINT_FORMAT,
    CHECKPOINT_NAME,
    CHECKPOINT_OPTIONAL,
    CHECKPOINT_PREV_NAME,
    CHECKPOINT_TMP_NAME,
    FORMAT_VERSION,
    FRAME_CONVENTION,
    REQUIRED_ATTRS,
    SHAPE_KEYS,
    TRAJECTORY_FORMAT,
    TRAJECTORY_NAME,
    XDMF_NAME,
    open_read,
)
from pyrmb.trajio.writer import TrajectoryWriter, check_continuable
from pyrmb.xdmf import XDMF_MAX_FRAMES, write_xdmf

#: The lock-free read-only open under its former name, for pyrmb.xdmf.
_open_read = open_read

__all__ = [
    "TRAJECTORY_FORMAT",
    "CHECKPOINT_FORMAT",
    "FORMAT_VERSION",
    "FRAME_CONVENTION",
    "TRAJECTORY_NAME",
    "CHECKPOINT_NAME",
    "CHECKPOINT_PREV_NAME",
    "CHECKPOINT_TMP_NAME",
    "XDMF_NAME",
    "XDMF_MAX_FRAMES",
    "REQUIRED_ATTRS",
    "SHAPE_KEYS",
    "CHECKPOINT_ATTRS",
    "CHECKPOINT_DATASETS",
    "CHECKPOINT_OPTIONAL",
    "TrajectoryWriter",
    "Trajectory",
    "RecordedShape",
    "read_trajectory",
    "read_segments",
    "write_xdmf",
    "write_checkpoint",
    "load_checkpoint",
    "check_frames",
    "check_continuable",
    "run_files",
    "set_aside",
    "PARTIAL",
    "RUN_FILE_PREFIXES",
]
