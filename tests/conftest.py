"""Shared fixtures: where the public datasets are, and a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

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
