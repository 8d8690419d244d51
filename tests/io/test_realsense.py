"""``p2ag run --realsense-file``: a recording made here by a software device (no camera), played back
through the same code path as a live camera, against the scene's truth."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrealsense2", reason="RealSense support needs pyrealsense2 (pip install 'p2ag[realsense]', "
                    "and Debian's libusb-1.0-0)", exc_type=ImportError)

from p2ag.io.realsense import RealSenseSource  # noqa: E402
from p2ag.synthetic import render_spheres  # noqa: E402

from .realsense_scene import COLOUR, record, scene_frames, surface_error  # noqa: E402

RUN = ["--segmenter", "classical", "--no-classifier"]
N = 6


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path, truth = record(tmp_path_factory.mktemp("rs") / "scene.db3", N)
    return path, truth


def run_main(*args) -> tuple[int, str]:
    from p2ag.cli import main

    try:
        main([str(a) for a in args])
        return 0, ""
    except SystemExit as exc:
        return int(exc.code or 0), ""


def records(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(out.glob("[0-9]*.json"))]


@pytest.mark.parametrize("align", ["librealsense", "p2ag"])
def test_playback_gives_the_true_3d_points(recording, tmp_path, align, capfd):
    path, truth = recording
    out = tmp_path / "out"
    rc, _ = run_main("run", "--realsense-file", path, "--out", out, *RUN, "--all-frames", "--realsense-align", align)
    err = capfd.readouterr().err
    assert rc == 0, err
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "complete" and run["ended"] == "end of recording"
    # librealsense's syncer hands out the first depth and colour frames apart, before it has seen both
    # streams: those (one, rarely two) are dropped, and counted
    assert run["received"] == N and N - 2 <= run["processed"] <= N - 1 and run["dropped"] == N - run["processed"]
    recs = records(out)
    assert [r["frame_number"] for r in recs] == list(range(N - run["processed"], N)) and all(r["frame_id"] for r in recs)
    errors = [surface_error(f, truth[r["frame_number"]]) for r in recs for f in r["fruits"]]
    assert len(errors) == 3 * run["processed"]
    assert np.median(errors) < 0.001 and max(errors) < 0.003, errors
    assert (out / "000000_overlay.png").is_file()
    assert f"aligned by {align}" in err


def test_librealsense_align_and_p2ag_registration_agree(recording):
    path, truth = recording
    frames = {}
    for align in ("librealsense", "p2ag"):
        src = RealSenseSource.open_file(path, align=align, all_frames=True)
        frames[align] = {e["frame_number"]: f for f, e in src.frames()}
        src.close()
    both = sorted(set(frames["librealsense"]) & set(frames["p2ag"]))
    assert len(both) >= N - 2 and both[-1] == N - 1
    for n in both:
        a, b = frames["librealsense"][n].depth_m, frames["p2ag"][n].depth_m
        true = render_spheres(truth[n], COLOUR)[0].depth_m
        fruit = (true < 1.0) & (a > 0) & (b > 0)
        assert fruit.sum() > 2000
        assert np.median(np.abs(a[fruit] - b[fruit])) < 0.0005
        assert abs(np.median(b[fruit] - true[fruit])) < 0.001  # registered depth against the renderer's colour-camera depth
        assert ((a > 0) != (b > 0)).mean() < 0.01  # the same pixels covered


def test_max_frames_and_real_time_counts(recording, tmp_path, capfd):
    path, _ = recording
    rc, _ = run_main("run", "--realsense-file", path, "--out", tmp_path / "a", *RUN, "--all-frames", "--max-frames", 2)
    assert rc == 0
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert run["processed"] == 2 and run["ended"] == "max frames" and len(records(tmp_path / "a")) == 2
    rc, _ = run_main("run", "--realsense-file", path, "--out", tmp_path / "b", *RUN, "--no-overlays")  # real time
    assert rc == 0, capfd.readouterr().err
    run = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run["received"] >= run["processed"] >= 1 and run["dropped"] == run["received"] - run["processed"]
    assert len(records(tmp_path / "b")) == run["processed"]


def _one_line(capfd, rc: int) -> str:
    err = capfd.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("p2ag: error: "), err
    return err[0]


def test_bad_recordings_are_one_line(recording, tmp_path, capfd):
    from p2ag.io.realsense import write_recording
    from tests.fuzz.recordings import make_bag

    from .realsense_scene import DEPTH, T_COLOUR_DEPTH

    path, _ = recording
    frames, _ = scene_frames(2)
    colour_only = write_recording(tmp_path / "colour_only.db3", frames, COLOUR, DEPTH, T_COLOUR_DEPTH, depth_stream=False)
    other = make_bag(tmp_path / "p2ag_bag")
    truncated = tmp_path / "truncated.db3"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 100)
    cases = {
        "no depth stream": (colour_only, "has no depth stream"),
        "another recorder's bag": (next(other.glob("*.db3")), "(of Native ROS2 Recording) has no depth stream"),
        "truncated": (truncated, "cannot be read as a librealsense recording"),
        "junk .bag": (junk, "cannot be read as a librealsense recording"),
        "missing": (tmp_path / "nope.db3", "recording not found"),
        "a folder": (other, "not a file"),
        "suffix": (other / "metadata.yaml", "not a librealsense recording: expected a .db3"),
    }
    for name, (p, text) in cases.items():
        out = tmp_path / f"out_{name.replace(' ', '_')}"
        rc, _ = run_main("run", "--realsense-file", p, "--out", out, *RUN)
        line = _one_line(capfd, rc)
        assert text in line, (name, line)
        assert not out.exists(), name


def test_option_errors_are_one_line(recording, tmp_path, capfd):
    path, _ = recording
    for args, text in (((), "--max-frames: only with --realsense"), (("--bag", tmp_path), "exactly one input"),
                       (("--max-dt", 0.1), "--max-dt: only with --bag"), (("--max-frames", 0), "--max-frames must be at least 1"),
                       (("--realsense-align", "magic"), "--realsense-align must be")):
        rc, _ = run_main("run", "--realsense-file", path, "--out", tmp_path / "o", *RUN, *args) if args != () else \
            run_main("run", "--out", tmp_path / "o", *RUN, "--max-frames", 3)
        line = _one_line(capfd, rc)
        assert text in line, line
    rc, _ = run_main("run", "--realsense", "--out", tmp_path / "o", *RUN)  # no camera on this machine
    line = _one_line(capfd, rc)
    assert "no RealSense camera is connected" in line or "no camera with this serial" in line
    assert not (tmp_path / "o").exists()


def test_sigterm_ends_a_stream_with_a_complete_output(tmp_path):
    path, _ = record(tmp_path / "long.db3", 45)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[2] / "src"), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "p2ag.cli", "run", "--realsense-file", str(path), "--out", str(out), *RUN,
                             "--all-frames"], stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while not list(out.glob("000001.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "complete" and run["ended"] == "interrupted", run
    assert 2 <= run["processed"] < 45 and len(records(out)) == run["processed"]
    assert (out / f"{run['processed'] - 1:06d}_overlay.png").is_file()  # the last frame whole
    assert not list(out.glob(".*tmp*"))
