"""Errors that reach the user as one line and exit status 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad input from the user: a file that is missing, corrupt or inconsistent.

    The message is one line that names the file (when there is one) and the fault. The CLI
    prints it to stderr and exits with status 2.
    """

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        self.fault = message
        super().__init__(f"{path}: {message}" if path is not None else message)


def error_line(exc: BaseException) -> str:
    """The one line ``p2ag.cli.main`` prints for ``exc`` (bad input, an OS fault, or an internal error)."""
    if isinstance(exc, InputError):
        return f"p2ag: error: {exc}"
    if isinstance(exc, OSError):
        return f"p2ag: error: {exc.filename or ''}: {exc.strerror or exc}".replace(": : ", ": ")
    return f"p2ag: internal error: {type(exc).__name__}: {exc} (set P2AG_DEBUG=1 for a traceback)"
