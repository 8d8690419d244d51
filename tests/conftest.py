"""Shared fixtures: where the public datasets are, and a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# Tests that skip without MuJoCo import it (pytest.importorskip) before p2ag.sim.gl can choose its
# OpenGL back end, so the suite chooses it first, as p2ag.sim.gl would.
os.environ.setdefault("MUJOCO_GL", "egl")


REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data, or skip the test with the reason."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"public datasets not found at {SHARED_DATA}")
    return SHARED_DATA


def _run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "p2ag.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def run_cli():
    """``run_cli(*args)`` runs ``p2ag ARGS`` in a fresh interpreter, as a user would."""
    return _run_cli


@pytest.fixture(scope="session")
def sphere_frames(tmp_path_factory) -> Path:
    """A frame folder of one synthetic 320x240 RGB-D frame (``f0``) with two ripe fruit."""
    import numpy as np

    from p2ag.io.frames import FrameFolderWriter
    from p2ag.synthetic import Sphere, render_spheres
    from p2ag.types import CameraIntrinsics

    root = tmp_path_factory.mktemp("sphere_frames")
    cam = CameraIntrinsics.from_fov(320, 240, np.deg2rad(58))
    frame, _ = render_spheres([Sphere((0.0, 0.0, 0.5), 0.035, "ripe"), Sphere((0.1, 0.05, 0.6), 0.03, "ripe")], cam, seed=1, name="f0")
    w = FrameFolderWriter(root, cam)
    w.add("f0", frame.rgb, frame.depth_m, frame.T_base_cam)
    w.close()
    return root
