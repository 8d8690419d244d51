"""Errors that reach the user as one line and exit status 2."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence


class InputError(Exception):
    r"""Bad input from the user: a file that is missing, corrupt or inconsistent, or an option value
    out of range.

    The message is one line that names the file (when there is one) and the fault. The CLI
    prints it to stderr and exits with status 2.

    Domain packages never name a command-line flag. ``option`` names the parameter whose value is
    at fault, as the domain function spells it (``max_views``), and the message reads after it
    (``"must be at least 1, got 0"``); ``mentions`` are other parameters the message names as
    ``\`name\``` (``"pass `overwrite`"``). :func:`p2ag.cli.main` spells each as the command's flag
    (``--max-views must be at least 1, got 0``, ``pass --overwrite``); ``str()`` of the error, for
    library callers, spells them as the parameters (```max_views` must be ...``).
    """

    def __init__(self, message: str, path: str | Path | None = None, option: str | None = None,
                 mentions: Sequence[str] = ()):
        self.path = None if path is None else Path(path)
        self.fault = message
        self.option = option
        self.mentions = tuple(mentions)
        super().__init__(self.render())

    @property
    def options(self) -> tuple[str, ...]:
        """Every parameter the message names: ``option`` first, then ``mentions``."""
        return ((self.option,) if self.option else ()) + self.mentions

    def render(self, spell: Callable[[str], str] | None = None) -> str:
        """The one line, each parameter it names spelled by ``spell`` (default: ```name```)."""
        spell = spell or (lambda name: f"`{name}`")
        message = self.fault
        for name in self.mentions:
            message = message.replace(f"`{name}`", spell(name))
        if self.option:
            message = f"{spell(self.option)} {message}"
        return f"{self.path}: {message}" if self.path is not None else message


def error_line(exc: BaseException) -> str:
    """The one line ``p2ag.cli.main`` prints for ``exc`` (bad input, an OS fault, or an internal error)."""
    if isinstance(exc, InputError):
        return f"p2ag: error: {exc}"
    if isinstance(exc, OSError):
        return f"p2ag: error: {exc.filename or ''}: {exc.strerror or exc}".replace(": : ", ": ")
    return f"p2ag: internal error: {type(exc).__name__}: {exc} (set P2AG_DEBUG=1 for a traceback)"
