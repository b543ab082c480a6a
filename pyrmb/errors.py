"""User-facing errors: bad options and files, failed writes (one line each, exit status 2)."""
from contextlib import contextmanager
import re

__all__ = ["UserError", "WriteError", "reason", "writing"]


class UserError(Exception):
    """An error the user can fix (bad option, bad file).  Printed on one line, exit status 2."""


class WriteError(UserError):
    """A file could not be written: ``cannot write PATH: REASON``."""

    def __init__(self, path, exc):
        self.path, self.reason = str(path), reason(exc)
        super().__init__(f"cannot write {self.path}: {self.reason}")


_H5_REASON = re.compile(r"error message = '([^']*)'")


def reason(exc):
    """The operating system's reason of an OSError, also when h5py wrapped it in its own text."""
    if getattr(exc, "strerror", None):
        return exc.strerror
    m = _H5_REASON.search(str(exc))
    return m.group(1) if m else str(exc)


@contextmanager
def writing(path):
    """Turn an OSError raised while writing `path` into a WriteError naming it."""
    try:
        yield
    except WriteError:
        raise
    except OSError as exc:
        raise WriteError(path, exc) from None
