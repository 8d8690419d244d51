"""``p2ag batch --engine ray`` on a real local Ray cluster of 2 CPUs gives the local engine's files."""

from __future__ import annotations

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
