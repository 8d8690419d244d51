"""Off-screen OpenGL for MuJoCo: the backend default and one clear error when no context can be made.

Importing this module sets ``MUJOCO_GL=egl`` unless the user chose a backend, then imports
mujoco; a missing GL library becomes one :class:`~p2ag.errors.InputError` line naming the fix.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from p2ag.errors import InputError  # noqa: E402


def gl_fault(exc: BaseException) -> str:
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    return (f"cannot create an OpenGL context for MuJoCo (MUJOCO_GL={backend}: {type(exc).__name__}: {exc}); "
            "set MUJOCO_GL=egl (Debian packages libegl1 libgl1-mesa-dri) or MUJOCO_GL=osmesa (Debian package libosmesa6)")


try:
    import mujoco  # noqa: E402, F401 - re-exported for the other sim modules
except Exception as _exc:  # noqa: BLE001 - a missing GL library surfaces as many error types
    raise InputError(gl_fault(_exc)) from None


class GLContextError(InputError):
    """No OpenGL context for the renderer (the message names the backend and the packages)."""
