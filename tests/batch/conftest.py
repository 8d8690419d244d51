"""Small simulated frame folders for the batch tests: three plants and one corrupt folder."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path


import pytest  # noqa: E402

COMMON = ("--segmenter", "classical", "--no-overlays")


@pytest.fixture(scope="session")
def batch_inputs(tmp_path_factory) -> dict[str, Path]:
    """row0..row2: one simulated plant each (four views, 160x120, ideal depth, poses); bad: row0 with a corrupt image."""
    from p2ag.sim.dataset import write_dataset

    root = tmp_path_factory.mktemp("batch_inputs")
    rows = {}
    for i in range(3):
        rows[f"row{i}"] = root / f"row{i}"
        write_dataset(rows[f"row{i}"], plants=1, seed=20 + i, width=160, height=120, progress=False)
    bad = root / "bad"
    shutil.copytree(rows["row0"], bad)
    sorted((bad / "rgb").iterdir())[1].write_bytes(b"not a png")
    rows["bad"] = bad
    return rows


def frame_files(folder: Path) -> dict[str, bytes]:
    """Every per-frame file of one input's output folder, by name (``p2ag run``'s own manifest,
    run.json, is not a per-frame file: batch keeps its manifest at the top of OUT)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and p.name != "run.json"}


def frame_jsons(folder: Path) -> list[Path]:
    """The per-frame JSON records of one input's output folder (not its run.json), sorted."""
    return sorted(p for p in folder.glob("*.json") if p.name != "run.json" and not p.name.startswith("."))


def read_summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def p2ag(*args, timeout: float = 300) -> subprocess.CompletedProcess:
    """``p2ag ARGS`` in a fresh interpreter (for module-scoped fixtures, where ``run_cli`` is not available)."""
    return subprocess.run([sys.executable, "-m", "p2ag.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def batch(capsys):
    """``batch(*args)`` runs ``p2ag batch ARGS`` in this process through ``p2ag.cli.main`` (returncode, stderr)."""
    from p2ag.cli import main

    def call(*args) -> subprocess.CompletedProcess:
        capsys.readouterr()
        try:
            main(["batch", *map(str, args)])
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        return subprocess.CompletedProcess(["p2ag", "batch", *map(str, args)], code, "", capsys.readouterr().err)

    return call
