"""``p2ag batch --engine ray`` on a real local Ray cluster of 2 CPUs gives the local engine's files."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import COMMON, frame_files, read_summary

SAME = ("name", "status", "error", "frames", "fruits", "by_label", "unique_fruits", "unique_by_label")


def test_ray_engine_gives_the_local_engine_results(batch_inputs, tmp_path, run_cli, batch):
    paths = [batch_inputs[k] for k in ("row0", "row2", "bad")]
    local = batch("--inputs", *paths, "--out", tmp_path / "local", "--workers", "1", *COMMON)
    ray = run_cli("batch", "--inputs", *paths, "--out", tmp_path / "ray", "--engine", "ray", "--workers", "2", *COMMON)
    assert local.returncode == ray.returncode == 1, ray.stderr
    s_local, s_ray = read_summary(tmp_path / "local"), read_summary(tmp_path / "ray")
    assert (s_ray["engine"], s_ray["workers"]) == ("ray", 2) and s_ray["startup_s"] > 0
    assert [{k: r[k] for k in SAME} for r in s_ray["inputs"]] == [{k: r[k] for k in SAME} for r in s_local["inputs"]]
    assert s_ray["totals"] == s_local["totals"]
    for name in ("row0", "row2"):
        files = frame_files(tmp_path / "ray" / name)
        assert len(files) == 4 and files == frame_files(tmp_path / "local" / name)
    # Ray's own logging stays out of the user's terminal
    assert "INFO" not in ray.stderr and "Ray instance" not in ray.stderr, ray.stderr


@pytest.mark.slow  # about 20 s: starts a cluster with `ray start --head`, then joins it
def test_ray_engine_joins_an_existing_cluster(batch_inputs, tmp_path, batch):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token",
           "PYTHONPATH": os.pathsep.join([src, *filter(None, [os.environ.get("PYTHONPATH")])])}
    ray_cli = str(Path(sys.executable).with_name("ray"))
    head = subprocess.Popen([ray_cli, "start", "--head", "--num-cpus=2", "--include-dashboard=false", f"--port={port}", "--block"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        paths = [batch_inputs[k] for k in ("row0", "row2")]
        local = batch("--inputs", *paths, "--out", tmp_path / "local", "--workers", "1", *COMMON)
        assert local.returncode == 0, local.stderr
        for _ in range(60):
            r = subprocess.run([sys.executable, "-m", "p2ag.cli", "batch", "--inputs", *map(str, paths), "--out",
                                str(tmp_path / "joined"), "--engine", "ray", "--ray-address", f"127.0.0.1:{port}",
                                "--workers", "3", *COMMON], env=env, capture_output=True, text=True, timeout=120)
            if r.returncode == 0 or "Failed to connect" not in r.stderr:
                break
            time.sleep(1)  # the head is still starting
        assert r.returncode == 0, r.stderr
        s = read_summary(tmp_path / "joined")
        assert (s["engine"], s["workers"]) == ("ray", 2)  # cut to the cluster's 2 CPUs
        for name in ("row0", "row2"):
            assert frame_files(tmp_path / "joined" / name) == frame_files(tmp_path / "local" / name)
    finally:
        head.terminate()  # `ray start --block` stops the cluster it started
        head.wait(timeout=60)
