"""User-facing errors: bad options and files, failed writes (one line each, exit status 2)."""

from contextlib import contextmanager
import os
import re
import tempfile

__all__ = ["UserError", "WriteError", "reason", "writing", "read_text", "check_output_folder"]


class UserError(Exception):
    """An error the user can fix (bad option, bad file).  Printed on one line, exit status 2."""


class WriteError(UserError):
    """A file could not be written: ``cannot write PATH: REASON``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    exc : Exception
        The failure; its reason is taken by :func:`reason`.
    """

    #: Set once a write failed: HDF5 then fails again on every flush of the open file, down to
    #: the clean-up of its handles, and those echoes are not reported (see pyrmb.cli.app).
    happened = False
    #: Set once HDF5 failed to write: closing that file can then crash HDF5 (see pyrmb.cli.app).
    hdf5 = False
    #: (path, reason) of a write failure that HDF5 reported from a destructor (h5py cannot raise
    #: it there); the writer checks it after each write (take_pending).
    pending = None

    def __init__(self, path, exc):
        self.path, self.reason = str(path), reason(exc)
        WriteError.happened = True
        super().__init__(f"cannot write {self.path}: {self.reason}")

    @classmethod
    def note_hdf5(cls, text):
        """Record a write failure from the text of an HDF5 message.

        Parameters
        ----------
        text : str
            HDF5's message ('file write failed: ... filename = 'P', ... error message = 'R'').

        Returns
        -------
        bool
            Whether the text reports a write failure.
        """
        if _H5_WRITE_FAILED not in text:
            return False
        path = _H5_FILE.search(text)
        if cls.pending is None:
            cls.pending = (path.group(1) if path else "an HDF5 file", reason(RuntimeError(text)))
        cls.happened = cls.hdf5 = True
        return True

    @classmethod
    def take_pending(cls):
        """Raise the WriteError of a failure noted by :meth:`note_hdf5`, if any."""
        if cls.pending is not None:
            path, why = cls.pending
            cls.pending = None
            raise cls(path, OSError(0, why))


_H5_REASON = re.compile(r"error message = '([^']*)'")
_H5_FILE = re.compile(r"filename = '([^']*)'")
_H5_WRITE_FAILED = "file write failed"


def reason(exc):
    """The operating system's reason of an OSError, also when h5py wrapped it in its own text.

    Parameters
    ----------
    exc : Exception

    Returns
    -------
    str
    """
    if getattr(exc, "strerror", None):
        return exc.strerror
    m = _H5_REASON.search(str(exc))
    return m.group(1) if m else str(exc)


@contextmanager
def writing(path):
    """Turn an OSError raised while writing into a WriteError naming the file.

    Parameters
    ----------
    path : str or os.PathLike
        The file named when the error carries no file name.
    """
    try:
        yield
    except WriteError:
        raise
    except OSError as exc:
        raise WriteError(getattr(exc, "filename", None) or path, exc) from None
    except RuntimeError as exc:  # h5py's flush reports a failed write this way
        if _H5_WRITE_FAILED not in str(exc):
            raise
        WriteError.hdf5 = True
        raise WriteError(path, exc) from None


def on_rank0(comm, fn, errors):
    """Call fn() on rank 0 and tell every rank whether it raised (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    fn : callable
        Called without arguments on rank 0 only.
    errors : exception class or tuple of them
        The exceptions of fn that are caught and shared.

    Returns
    -------
    result : tuple or None
        ``(fn(),)`` on rank 0 when it returned, else None.
    problem : str or None
        The message of the exception fn raised, the same on every rank; None if it returned.
    """
    result, problem = None, None
    if comm.rank == 0:
        try:
            result = (fn(),)
        except errors as exc:
            problem = str(exc)
    return result, comm.bcast(problem)


def rank0_call(comm, fn, broadcast=True):
    """fn() on rank 0; a UserError it raises is raised on every rank (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    fn : callable
        Called without arguments on rank 0 only.
    broadcast : bool
        Broadcast fn's result to every rank (else the other ranks get None).

    Returns
    -------
    object
        fn's result (on rank 0 only unless `broadcast`).

    Raises
    ------
    UserError
        On every rank, if fn raised one on rank 0: a clean exit 2 everywhere.
    """
    result, problem = on_rank0(comm, fn, UserError)
    if problem:
        raise UserError(problem)
    result = result[0] if result else None
    return comm.bcast(result) if broadcast else result


#: Characters a text input file may not hold: C0 controls but tab, line feed and carriage return,
#: DEL and the C1 controls (NUL ends a C string in PETSc, the others split or hide words).
_CONTROL = re.compile("[\x00-\x08\x0b-\x0c\x0e-\x1f\x7f-\x9f]")


def read_text(path, what):
    """The text of an input file (UTF-8), or a UserError naming the file and the line.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, for the message (e.g. ``"options file"``).

    Returns
    -------
    str

    Raises
    ------
    UserError
        For a folder, a file that cannot be read, bytes that are not UTF-8, or a control
        character (see ``_CONTROL``): ``WHAT PATH: ...`` or ``PATH:LINE: ...``.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except IsADirectoryError:
        raise UserError(f"{what} {path} is a folder, not a file") from None
    except OSError as exc:
        raise UserError(f"{what} {path}: cannot read it ({reason(exc)})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise UserError(
            f"{path}:{line}: byte 0x{data[exc.start]:02x} is not UTF-8 text: not a text {what}"
        ) from None
    bad = _CONTROL.search(text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise UserError(f"{path}:{line}: control character 0x{ord(bad.group()):02x}: not a text {what}")
    return text


def check_output_folder(path, flag):
    """Check, without creating anything, that the output folder `path` is or can be made.

    The folder must be a folder where a file can be written, or be missing below a folder
    where a folder can be made (tried with a temporary folder, removed again).

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.
    flag : str
        The option that names it, for the message (e.g. ``"-o"``).

    Raises
    ------
    UserError
        ``FLAG PATH: ...`` naming what is in the way (a file, a broken link, no permission).
    """
    head = f"{flag} {path}"
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise UserError(f"{head}: is a file, not a folder")
        try:
            fd, probe = tempfile.mkstemp(dir=path, prefix=".pyrmb_write_test")
            os.close(fd)
            os.remove(probe)
        except OSError as exc:
            raise UserError(f"{head}: cannot write in it ({reason(exc)})") from None
        return
    above = os.path.abspath(path)
    while not os.path.exists(above):
        if os.path.lexists(above):
            raise UserError(f"{head}: {above} is a broken symbolic link")
        above = os.path.dirname(above)
    if not os.path.isdir(above):
        raise UserError(f"{head}: {above} is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(dir=above, prefix=".pyrmb_write_test"))
    except OSError as exc:
        raise UserError(f"{head}: cannot create it in {above} ({reason(exc)})") from None
