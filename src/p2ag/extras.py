"""The optional parts of p2ag (pip extras) and the one place that imports them for an option.

The core (``p2ag run --frames``, ``plan --frames``, ``batch --engine local``, ``models``) needs only
the core dependencies. An option that needs more calls :func:`require` at the option, before
anything is read or written; a missing extra is one line that names it::

    rosbags = require("ros", "p2ag run --bag")
    # InputError: p2ag run --bag needs the 'ros' extra: pip install 'p2ag[ros]'

The extras and their packages are declared in pyproject.toml ``[project.optional-dependencies]``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from p2ag.errors import InputError

#: extra -> the module that stands for it (the first import an option of that extra makes)
EXTRAS: dict[str, str] = {
    "sim": "mujoco",
    "ros": "rosbags",
    "rerun": "rerun",
    "ray": "ray",
    "train": "torch",
    "realsense": "pyrealsense2",
    "foxglove": "foxglove",
}


def missing_extra_message(extra: str, what: str | None) -> str:
    """The one line for a missing extra: ``WHAT needs the 'EXTRA' extra: pip install 'p2ag[EXTRA]'``
    (without ``WHAT`` when the error's ``option`` stands before it)."""
    return f"{what + ' ' if what else ''}needs the '{extra}' extra: pip install 'p2ag[{extra}]'"


def require(extra: str, what: str | None = None, module: str | None = None, option: str | None = None,
            mentions: tuple[str, ...] = ()) -> ModuleType:
    """Import the module of ``extra`` (or ``module``, one of that extra's packages) for ``what`` (a
    command, in words) or for the parameter ``option`` (a domain function's, which the CLI spells as
    its flag: :class:`~p2ag.errors.InputError`; ``mentions`` as there, for parameters ``what`` names).

    Returns the module. A module that is not installed raises :class:`InputError` with
    :func:`missing_extra_message`; one that is installed but fails to import says so in one line.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    name = module or EXTRAS[extra]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (exc.name == name.split(".")[0] or name.startswith(exc.name + ".")):
            raise InputError(missing_extra_message(extra, what), option=option, mentions=mentions) from None
        raise InputError(f"{what + ': ' if what else ''}the '{extra}' extra is installed but {name} cannot be imported "
                         f"(missing {exc.name}); reinstall it: pip install 'p2ag[{extra}]'", option=option, mentions=mentions) from None
    except ImportError as exc:
        raise InputError(f"{what + ': ' if what else ''}the '{extra}' extra is installed but {name} cannot be imported "
                         f"({' '.join(str(exc).split())}); reinstall it: pip install 'p2ag[{extra}]'", option=option, mentions=mentions) from None


def available(extra: str) -> bool:
    """Whether the module of ``extra`` can be found (without importing it)."""
    import importlib.util

    try:
        return importlib.util.find_spec(EXTRAS[extra]) is not None
    except ValueError:  # a module set to None in sys.modules (blocked)
        return False


def check(extra: str, what: str) -> None:
    """:func:`require` without importing: for an extra whose import has side effects that its own
    package sets up first (``sim``: MuJoCo picks its OpenGL back end when imported, in p2ag.sim.gl)."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    if not available(extra):
        raise InputError(missing_extra_message(extra, what))
