"""An interrupted ``p2ag batch`` (SIGKILL of the driver and its workers) leaves only whole files and resumes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

from .conftest import COMMON, frame_files, p2ag, read_summary

COPIES = 10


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


def test_a_killed_batch_leaves_whole_files_and_resumes(batch_inputs, tmp_path):
    big = tmp_path / "big"
    n_big = _long_input(batch_inputs["row1"], big)
    out = tmp_path / "out"
    args = [sys.executable, "-m", "p2ag.cli", "batch", "--inputs", batch_inputs["row0"], big, batch_inputs["row2"],
            "--out", out, "--workers", "2", *COMMON]
    proc = subprocess.Popen(list(map(str, args)), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list((out / "big").glob("*.json"))) < 3 and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker processes
        proc.wait()
    written = list((out / "big").glob("*.json"))
    assert 3 <= len(written) < n_big, "the kill came too late to test anything"
    for p in written:  # only whole files: each parses
        assert json.loads(p.read_text())["frame"] == p.stem
    manifest = json.loads((out / "batch_manifest.json").read_text()) if (out / "batch_manifest.json").exists() else {"inputs": {}}
    assert "big" not in manifest["inputs"]

    res = p2ag("batch", "--inputs", batch_inputs["row0"], big, batch_inputs["row2"], "--out", out, "--workers", "2", *COMMON)
    assert res.returncode == 0, res.stderr
    status = {r["name"]: r["status"] for r in read_summary(out)["inputs"]}
    assert status["big"] == "ok"
    assert set(status.values()) <= {"ok", "skipped"}
    assert [k for k in status if status[k] == "skipped"] == sorted(manifest["inputs"])
    ref = p2ag("run", "--frames", big, "--out", tmp_path / "ref", *COMMON)
    assert ref.returncode == 0, ref.stderr
    assert frame_files(out / "big") == frame_files(tmp_path / "ref")  # no temporary leftovers, every frame whole
    assert len(frame_files(out / "big")) == n_big
