"""Fixtures of the fuzz suite: a small frame folder to mutate, and the checks every case must pass.

A case is judged on what a user sees:

- rejected input: exit status 2, exactly one line on stderr (``p2ag: error: ...``), no
  traceback, no codec chatter (libpng/libjpeg) and nothing new in the output folder;
- fine input: exit status 0 and every JSON output strict (no NaN/Infinity), each frame's
  record present."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest

from .mutations import make_folder

CODEC_WORDS = ("libpng", "libjpeg", "Corrupt JPEG", "Premature end", "IDAT", "CRC error", "Warning", "Traceback")


@pytest.fixture(scope="session")
def base_folder(tmp_path_factory) -> Path:
    return make_folder(tmp_path_factory.mktemp("fuzzbase") / "frames")


@pytest.fixture
def folder(base_folder, tmp_path) -> Path:
    """A fresh copy of the base folder for one case to mutate."""
    dst = tmp_path / "frames"
    shutil.copytree(base_folder, dst, symlinks=True)
    return dst


def run_main(capfd, *args) -> tuple[int, str, str]:
    """``p2ag ARGS`` in this process (fast); returns (exit status, stdout, stderr), fd-level captured."""
    from p2ag.cli import main

    capfd.readouterr()
    try:
        main([str(a) for a in args])
        rc = 0
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out, err = capfd.readouterr()
    return rc, out, err


def snapshot(path: Path) -> dict[str, int]:
    """Every entry under ``path`` (files with their sizes); {} when it does not exist."""
    if not path.exists() and not path.is_symlink():
        return {}
    if not path.is_dir():
        return {".": -1}
    return {str(p.relative_to(path)): (p.lstat().st_size if p.is_file() else -1) for p in sorted(path.rglob("*"))}


def strict_json(path: Path):
    """Parse ``path``, refusing NaN/Infinity as strict readers (browsers, jq, serde) do."""
    def bad(name):
        raise AssertionError(f"{path}: non-finite number {name} in JSON")

    return json.loads(path.read_text(), parse_constant=bad)


def assert_rejected(rc: int, err: str, before: dict, out: Path, what: str = "") -> str:
    lines = err.strip().splitlines()
    assert rc == 2, f"{what}: exit {rc}, stderr {err!r}"
    assert len(lines) == 1, f"{what}: {len(lines)} stderr lines: {err!r}"
    assert lines[0].startswith("p2ag: error: "), f"{what}: {lines[0]!r}"
    assert "Traceback" not in err and "internal error" not in err, f"{what}: {err!r}"
    assert snapshot(out) == before, f"{what}: output changed: {snapshot(out)}"
    return lines[0]


def assert_fine(rc: int, err: str, out: Path, names, what: str = "") -> None:
    assert rc == 0, f"{what}: exit {rc}, stderr {err!r}"
    assert not any(w in err for w in CODEC_WORDS), f"{what}: {err!r}"
    for name in names:
        rec = strict_json(out / f"{name}.json")
        assert rec["frame"] == name
        for fruit in rec["fruits"]:
            assert fruit["area_px"] > 0 and all(math.isfinite(v) for v in fruit["centroid_px"])
    manifest = strict_json(out / "run.json")
    assert manifest["status"] == "complete"
