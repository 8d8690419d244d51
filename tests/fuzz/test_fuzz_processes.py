"""The fuzz cases that need a process of their own: limits (memory, file size), signals and
concurrent runs. The quick ones run always; the long ones are marked slow (`make test-slow`)."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import snapshot, strict_json
from .mutations import CASES, FRAME_NAMES, RUN, make_folder, png_bomb

CLI = [sys.executable, "-m", "p2ag.cli"]


def _limits(address_space: int | None = None, file_size: int | None = None):
    def apply():
        if address_space is not None:
            resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))
        if file_size is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))
    return apply


def _one_error_line(res: subprocess.CompletedProcess) -> str:
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith("p2ag: error: "), res.stderr
    assert "Traceback" not in res.stderr
    return lines[0]


def _wait_for(predicate, timeout: float = 60.0, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return False


def test_a_full_disk_names_the_file_and_leaves_nothing(base_folder, tmp_path):
    out = tmp_path / "out"
    res = subprocess.run([*CLI, "run", "--frames", base_folder, "--out", out, "--segmenter", "classical"],
                         capture_output=True, text=True, timeout=120, preexec_fn=_limits(file_size=4096))
    line = _one_error_line(res)
    assert "_overlay.png" in line and str(out) in line  # the file that could not be written
    assert not out.exists()  # the run created the folder: rolled back whole


def test_sigterm_during_a_run_rolls_it_back(tmp_path):
    frames = make_folder(tmp_path / "frames", names=[f"n{i:03d}" for i in range(40)], jpeg=None, size=(320, 240))
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, "run", "--frames", frames, "--out", out, "--segmenter", "classical"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: len(list(out.glob("n*.json"))) >= 2), "the run wrote nothing"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and "interrupted" in err
    assert not out.exists()


# ----------------------------------------------------------------------------- slow
def _sample(fault_class: str, n: int):
    return [c for c in CASES if c.fault_class == fault_class][:n]


@pytest.mark.slow
@pytest.mark.parametrize("case", _sample("tiny_frame", 7) + _sample("not_an_image", 10) + _sample("image_bitflip", 12),
                         ids=lambda c: c.id)
def test_fuzz_cases_with_the_default_segmenter(case, folder, tmp_path, capfd):
    from .conftest import assert_fine, assert_rejected, run_main

    out = tmp_path / "out"
    args = case.mutate(folder, out) or ["run", "--frames", folder, "--out", out]
    args = [a for a in args if a not in RUN]
    rc, _, err = run_main(capfd, *args)
    if case.expect == "reject" or (case.expect == "either" and rc != 0):
        assert_rejected(rc, err, {}, out, case.id)
    else:
        frames = Path(args[args.index("--frames") + 1])
        assert_fine(rc, err, out, sorted(p.stem for p in (frames / "rgb").iterdir()), case.id)
        assert "yolact" in strict_json(out / "run.json")["segmenter"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["rgb_20000", "rgb16_20000", "camera_and_rgb_20000", "matching_96MP"])
def test_decompression_bombs_fail_fast_under_a_memory_cap(kind, folder, tmp_path):
    rgb = folder / "rgb" / "f0.png"
    if kind == "rgb_20000":
        rgb.write_bytes(png_bomb(20000, 20000))
    elif kind == "rgb16_20000":
        rgb.write_bytes(png_bomb(20000, 20000, 16))
    else:
        w, h = (20000, 20000) if kind == "camera_and_rgb_20000" else (12000, 8000)
        cam = json.loads((folder / "camera.json").read_text())
        cam.update(width=w, height=h, fx=float(w), fy=float(w), cx=w / 2, cy=h / 2)
        (folder / "camera.json").write_text(json.dumps(cam))
        rgb.write_bytes(png_bomb(w, h))
    out = tmp_path / "out"
    t0 = time.monotonic()
    res = subprocess.run([*CLI, "run", "--frames", folder, "--out", out, *RUN], capture_output=True, text=True,
                         timeout=120, preexec_fn=_limits(address_space=3 << 30))
    line = _one_error_line(res)
    assert time.monotonic() - t0 < 60
    assert ("pixels" in line or "cannot be read" in line) and not out.exists()


@pytest.mark.slow
def test_sigkill_leaves_only_complete_files_and_an_incomplete_manifest(tmp_path):
    frames = make_folder(tmp_path / "frames", names=[f"n{i:03d}" for i in range(60)], jpeg=None, size=(320, 240))
    out = tmp_path / "out"
    args = [*CLI, "run", "--frames", frames, "--out", out, "--segmenter", "classical"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _wait_for(lambda: len(list(out.glob("n*.json"))) >= 3)
    proc.kill()
    proc.wait(timeout=30)
    assert strict_json(out / "run.json")["status"] == "incomplete"
    for p in out.glob("n*.json"):
        assert strict_json(p)["frame"] == p.stem  # every file with its final name is whole
    res = subprocess.run(args, capture_output=True, text=True, timeout=300)  # the kernel released the lock
    assert res.returncode == 0, res.stderr
    assert strict_json(out / "run.json")["status"] == "complete"
    assert sorted(p.stem for p in out.glob("n*.json")) == [f"n{i:03d}" for i in range(60)]


@pytest.mark.slow
def test_a_second_concurrent_run_into_the_same_folder_fails_with_one_line(tmp_path):
    frames = make_folder(tmp_path / "frames", names=[f"n{i:03d}" for i in range(200)], jpeg=None, size=(320, 240))
    out = tmp_path / "out"
    first = subprocess.Popen([*CLI, "run", "--frames", frames, "--out", out, "--segmenter", "classical"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: (out / "run.json").exists())
    before = snapshot(out)
    second = subprocess.run([*CLI, "run", "--frames", frames, "--out", out, "--segmenter", "classical", "--no-classifier"],
                            capture_output=True, text=True, timeout=120)
    line = _one_error_line(second)
    assert "another p2ag run" in line
    first.communicate(timeout=300)
    assert first.returncode == 0
    after = snapshot(out)
    assert ".p2ag-run.lock" not in after and set(before) - {".p2ag-run.lock"} <= set(after)
    assert strict_json(out / "run.json")["status"] == "complete"
    # every record comes from the first run (with a classifier), none from the refused one
    assert all("label" in f for p in out.glob("n*.json") for f in strict_json(p)["fruits"])


@pytest.mark.slow
def test_memory_is_flat_in_the_number_of_frames(tmp_path):
    def peak_mb(n: int) -> float:
        frames = make_folder(tmp_path / f"frames{n}", names=[f"n{i:03d}" for i in range(n)], jpeg=None, size=(320, 240))
        code = ("import resource, sys; from p2ag.cli import main\n"
                "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
        res = subprocess.run([sys.executable, "-c", code, "run", "--frames", frames, "--out", tmp_path / f"out{n}",
                              "--segmenter", "classical"], capture_output=True, text=True, timeout=900)
        assert res.returncode == 0, res.stderr
        return int(res.stdout.strip().splitlines()[-1]) / 1024

    small, large = peak_mb(5), peak_mb(200)
    assert large < small * 1.15 + 20, (small, large)


@pytest.mark.slow
def test_interrupted_simulate_cleans_its_temporary_folder(tmp_path):
    out = tmp_path / "sim"
    args = [*CLI, "simulate", "--out", out, "--plants", "3", "--width", "160", "--height", "120", "--seed", "3"]
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))

    def temporaries():
        return [p for p in tmp_path.iterdir() if p.name.startswith(".sim.")]

    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert _wait_for(lambda: any(any(p.rglob("*.png")) for p in temporaries()), timeout=120)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err
    assert temporaries() == [] and not out.exists()

    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    assert _wait_for(lambda: any(any(p.rglob("*.png")) for p in temporaries()), timeout=120)
    proc.kill()  # SIGKILL: nothing can clean up ...
    proc.wait(timeout=30)
    assert temporaries()
    res = subprocess.run(args, capture_output=True, text=True, timeout=600, env=env)  # ... the next run does
    assert res.returncode == 0, res.stderr
    assert temporaries() == [] and (out / "camera.json").is_file()
