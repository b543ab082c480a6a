"""What defines a run by content: the digests of the files it read (docs/formats.md#inputs).

A run is defined by what it read, not by the paths it was given.  Its options (those of every
``-options_file`` included, merged) are recorded by value in the ``options`` attribute.  The
other files it reads, the vertex files of its body shapes and the ``-rmb_config``
configuration, are recorded by their SHA-256 digest in the ``inputs`` attribute of the
trajectory and of every checkpoint, so that a restart refuses a file that was edited under the
same path (:func:`changed_inputs`).
"""

from __future__ import annotations

import hashlib
import json

from pyrmb.errors import UserError

__all__ = ["file_digest", "run_inputs", "changed_inputs"]

#: Bytes read at once while hashing a file.
READ_BYTES = 1 << 20


def file_digest(path) -> str:
    """The SHA-256 digest of a file's bytes, as 64 hex digits.

    Raises
    ------
    UserError
        The file cannot be read (the message names it).
    """
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while block := fh.read(READ_BYTES):
                h.update(block)
    except OSError as e:
        raise UserError(f"cannot read {path}: {e.strerror}") from None
    return h.hexdigest()


def run_inputs(shapes, config_file: str = "") -> dict:
    """The record of the files a run read: ``{"shape:<file>": digest, "config:<file>": digest}``.

    Parameters
    ----------
    shapes : sequence of pyrmb.bodies.shapes.Shape
        The run's species; built-in shapes (``source == "builtin"``) are defined by the code
        and have no file.
    config_file : str
        The ``-rmb_config`` file, or "" for a configuration made by the run itself.

    Returns
    -------
    dict
        Keys ``shape:PATH`` and ``config:PATH`` (the paths as given), values SHA-256 digests.
    """
    record = {f"shape:{s.source}": file_digest(s.source) for s in shapes if s.source != "builtin"}
    if config_file:
        record[f"config:{config_file}"] = file_digest(config_file)
    return record


def changed_inputs(recorded: str | None, now: dict) -> list:
    """The files whose content differs from what a run recorded when it started.

    Parameters
    ----------
    recorded : str or None
        The ``inputs`` attribute of a checkpoint (JSON of :func:`run_inputs`), or None for a
        checkpoint written before it was recorded (nothing to compare).
    now : dict
        :func:`run_inputs` of the restart.

    Returns
    -------
    list of str
        One phrase per difference (a file changed, added or no longer read), empty when the
        files are the same by content.
    """
    if recorded is None:
        return []
    try:
        then = json.loads(recorded)
    except (TypeError, ValueError):
        return [f"the checkpoint's record of its input files is not readable ({recorded!r:.60})"]
    out = []
    for key in sorted(set(then) | set(now)):
        kind, _, path = key.partition(":")
        if key not in now:
            out.append(f"the {kind} file {path} was read by the run, not now")
        elif key not in then:
            out.append(f"the {kind} file {path} is read now, not by the run")
        elif then[key] != now[key]:
            out.append(
                f"the {kind} file {path} changed since the run started "
                f"(sha256 {then[key][:12]}... then, {now[key][:12]}... now)"
            )
    return out
