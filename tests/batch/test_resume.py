"""An interrupted ``p2ag batch`` (SIGKILL of everything, Ctrl-C, a killed worker) leaves only whole files and resumes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import COMMON, frame_files, frame_jsons, p2ag, read_summary

COPIES = 6


def _long_input(src, dst):
    """``src`` with each frame repeated COPIES times under new names (same pose), for a slow input."""
    shutil.copytree(src, dst)
    cam = json.loads((dst / "camera.json").read_text())
    for rgb in sorted((src / "rgb").iterdir()):
        for k in range(1, COPIES):
            name = f"{rgb.stem}_{k}"
            shutil.copy(rgb, dst / "rgb" / f"{name}.png")
            shutil.copy(src / "depth" / rgb.name, dst / "depth" / f"{name}.png")
            cam["frames"][name] = cam["frames"][rgb.stem]
    (dst / "camera.json").write_text(json.dumps(cam))
    return len(list((dst / "rgb").iterdir()))


@pytest.fixture(scope="module")
def big(batch_inputs, tmp_path_factory):
    """A slow input (row1's frames COPIES times over), its frame count, and what `p2ag run` writes for it."""
    root = tmp_path_factory.mktemp("big")
    n_big = _long_input(batch_inputs["row1"], root / "big")
    ref = p2ag("run", "--frames", root / "big", "--out", root / "ref", *COMMON)
    assert ref.returncode == 0, ref.stderr
    return root / "big", n_big, frame_files(root / "ref")


def _start(batch_inputs, big, out):
    args = [sys.executable, "-m", "p2ag.cli", "batch", "--inputs", batch_inputs["row0"], big, batch_inputs["row2"],
            "--out", out, "--workers", "2", *COMMON]
    # a shell would start it with Ctrl-C deliverable; Popen from pytest may inherit SIGINT ignored
    return subprocess.Popen(list(map(str, args)), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _finished_frames(folder: Path) -> list[Path]:
    """The per-frame JSON files under their final names (a write in progress is a hidden temporary file)."""
    return frame_jsons(folder)


def _wait_for_frames(proc, folder: Path, n: int) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(_finished_frames(folder)) < n and proc.poll() is None:
        time.sleep(0.05)


def _workers(pid: int) -> list[int]:
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(c) for c in children if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]


def _check_resumed(batch_inputs, big, out, finished_before):
    big, n_big, ref = big
    res = p2ag("batch", "--inputs", batch_inputs["row0"], big, batch_inputs["row2"], "--out", out, "--workers", "2", *COMMON)
    assert res.returncode == 0, res.stderr
    status = {r["name"]: r["status"] for r in read_summary(out)["inputs"]}
    assert status["big"] == "ok"
    assert sorted(k for k in status if status[k] == "skipped") == sorted(finished_before)
    assert all(status[k] == "ok" for k in status if k not in finished_before)
    assert frame_files(out / "big") == ref  # no temporary leftovers, every frame whole
    assert len(ref) == n_big


@pytest.mark.parametrize("sig", [signal.SIGKILL, pytest.param(signal.SIGINT, marks=pytest.mark.slow)], ids=["sigkill", "ctrl-c"])
def test_an_interrupted_batch_leaves_whole_files_and_resumes(batch_inputs, big, tmp_path, sig):
    out = tmp_path / "out"
    proc = _start(batch_inputs, big[0], out)
    try:
        _wait_for_frames(proc, out / "big", 3)
    finally:
        os.killpg(proc.pid, sig)  # the driver and its worker processes, as Ctrl-C in a terminal does
        _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "Traceback" not in err, err
    written = _finished_frames(out / "big")
    assert 3 <= len(written) < big[1], "the interruption came too late to test anything"
    # a kill may cut a write short: its temporary file is hidden, and the resumed run removes it (_check_resumed);
    # the input's lock file stays (the kernel released its lock) and run.json says the run is incomplete
    assert all((p.name.startswith(".p2ag-") and ".tmp" in p.name) or p.name == ".p2ag-run.lock"
               for p in (out / "big").iterdir() if p.name.startswith("."))
    assert json.loads((out / "big" / "run.json").read_text())["status"] == "incomplete"
    for p in written:  # only whole files: each parses
        assert json.loads(p.read_text())["frame"] == p.stem
    manifest = json.loads((out / "batch_manifest.json").read_text()) if (out / "batch_manifest.json").exists() else {"inputs": {}}
    assert "big" not in manifest["inputs"]
    _check_resumed(batch_inputs, big, out, manifest["inputs"])


@pytest.mark.slow  # about 10 s: the same machinery as the SIGKILL test, one worker at a time
def test_a_killed_worker_is_replaced_and_its_input_redone(batch_inputs, big, tmp_path):
    out = tmp_path / "out"
    proc = _start(batch_inputs, big[0], out)
    try:
        _wait_for_frames(proc, out / "big", 3)
        workers = _workers(proc.pid)
        assert workers, "no worker process found"
        for w in workers:  # every worker: whichever held big
            os.kill(w, signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    summary = read_summary(out)
    assert [r["status"] for r in summary["inputs"]] == ["ok", "ok", "ok"]
    assert summary["inputs"][1]["frames"] == big[1]
    assert frame_files(out / "big") == big[2]
