"""User-facing errors and the MPI-safe failure path."""


class UserError(Exception):
    """An error the user can fix (bad option, bad file).  Printed on one line, exit status 2."""
