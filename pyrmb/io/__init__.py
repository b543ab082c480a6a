"""The files of a run: trajectory, checkpoints, XDMF, input digests (docs/formats.md).

The readers and writers are serial h5py on rank 0 and never import petsc4py or mpi4py: the run
gathers the body state on rank 0 and hands plain numpy arrays to them, and the analysis reads
the same files without PETSc.  ``pyrmb.io.X`` reaches every public name of the modules:

``spec``
    format tags, file names, the attribute and dataset lists of docs/formats.md.
``writer``
    ``TrajectoryWriter(path, attrs, shapes, species)``: create ``trajectory.h5``;
    ``append(...)``, ``flush()``, ``close()``; ``TrajectoryWriter.reopen(path,
    truncate_to_frames=n)`` continues after a restart; ``add_segment(...)`` records a fresh
    start or a restart with the options it changed; ``check_continuable``.
``reader``
    ``read_trajectory(path)`` -> ``RecordedTrajectory``, a lazy, read-only view whose species
    are ``RecordedShape``; ``read_segments(path)``; ``check_frames``.
``checkpoint``
    ``write_checkpoint(folder, state)`` / ``load_checkpoint(folder)``: atomic checkpoints with
    the previous one kept as a fallback.
``guard``
    ``run_files(folder)`` (the "holds a run already" guard) and ``set_aside(folder, names)``.
``xdmf``
    ``write_xdmf(h5path)`` (re)writes the XDMF 3 companion so ParaView opens the trajectory.
``inputs``
    the digests of the files a run read.
``paraview_scene``
    a ``pvpython`` script that renders a run.

``pyrmb.io.Trajectory`` is the run-folder observer of the Python API (:mod:`pyrmb.api`),
loaded on first use (the API needs PETSc, the readers do not).
"""

from pyrmb.io.checkpoint import load_checkpoint, write_checkpoint
from pyrmb.io.guard import PARTIAL, RUN_FILE_PREFIXES, run_files, set_aside
from pyrmb.io.reader import RecordedShape, RecordedTrajectory, check_frames, read_segments, read_trajectory
from pyrmb.io.spec import (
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
)
from pyrmb.io.writer import TrajectoryWriter, check_continuable
from pyrmb.io.xdmf import XDMF_MAX_FRAMES, write_xdmf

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
    "RecordedTrajectory",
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


def __getattr__(name):
    if name == "Trajectory":
        from pyrmb.api import Trajectory

        return Trajectory
    raise AttributeError(f"module 'pyrmb.io' has no attribute {name!r}")
