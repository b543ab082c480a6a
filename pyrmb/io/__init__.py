"""Output of a run, for the Python API: the run-folder observer (``pyrmb.io.Trajectory``).

The file formats are in docs/formats.md; their readers and writers are ``pyrmb.trajio``.
"""

from pyrmb.api import Trajectory

__all__ = ["Trajectory"]
