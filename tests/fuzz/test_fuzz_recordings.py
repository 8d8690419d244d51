"""Hostile recordings through ``p2ag run``: each case ends in a complete output (exit 0) or one
line (exit 2) within a minute, with no traceback and no hang (a SIGALRM fails a case that hangs)."""

from __future__ import annotations

import shutil
import signal
from pathlib import Path

import pytest

from .conftest import assert_fine, assert_rejected, run_main, snapshot
from .recordings import BAG_CASES, RS_CASES, RUN, bag_args, make_bag

LIMIT_S = 60


@pytest.fixture(scope="session")
def base_bag(tmp_path_factory) -> Path:
    return make_bag(tmp_path_factory.mktemp("fuzzbag") / "bag")


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang(f"no answer within {LIMIT_S} s")


def run_limited(capfd, args) -> tuple[int, str, str]:
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT_S)
    try:
        return run_main(capfd, *args)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def judge(case, rc: int, err: str, before: dict, out: Path, names) -> None:
    if case.expect == "reject" or (case.expect == "either" and rc != 0):
        assert_rejected(rc, err, before, out, case.id)
    else:
        assert_fine(rc, err, out, names, case.id)


@pytest.mark.parametrize("case", BAG_CASES, ids=[c.id for c in BAG_CASES])
def test_hostile_bag(case, base_bag, tmp_path, capfd):
    bag = tmp_path / "bag"
    shutil.copytree(base_bag, bag)
    out = tmp_path / "out"
    args = case.mutate(bag, out)
    args = args if isinstance(args, list) else bag_args(bag, out)
    before = snapshot(out)
    rc, _, err = run_limited(capfd, args)
    names = sorted(p.stem for p in out.glob("[0-9]*.json")) if rc == 0 else []
    judge(case, rc, err, before, out, names)
    if rc == 0:
        assert names, f"{case.id}: no frame records"


def test_the_bag_set_covers_the_faults_of_issue_21():
    classes = {c.fault_class for c in BAG_CASES}
    assert {"bag_truncated", "bag_bitflip", "bag_metadata", "bag_empty", "bag_camera_info", "bag_image", "bag_depth",
            "bag_stamp", "bag_tf", "bag_tf_cycle"} <= classes
    ids = {c.id for c in BAG_CASES}
    assert {"bag_tf-quaternion_nan", "bag_tf-quaternion_zero", "bag_tf-translation_inf", "bag_tf-child_is_parent"} <= ids
    assert len(ids) == len(BAG_CASES) >= 28


# ----------------------------------------------------------------------------- librealsense recordings
@pytest.fixture(scope="session")
def base_recording(tmp_path_factory) -> Path:
    pytest.importorskip("pyrealsense2", reason="RealSense recordings need pyrealsense2 (pip install 'p2ag[realsense]', and "
                        "Debian's libusb-1.0-0)", exc_type=ImportError)
    from tests.io.realsense_scene import record

    return record(tmp_path_factory.mktemp("fuzzrs") / "scene.db3", 4)[0]


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c.fault_class == "rs_bitflip" else c for c in RS_CASES],
                         ids=[c.id for c in RS_CASES])
def test_hostile_realsense_recording(case, base_recording, tmp_path):
    """In a process of its own, so that a crash inside librealsense fails the case, not the run."""
    import os
    import subprocess
    import sys

    rec = tmp_path / "scene.db3"
    shutil.copy(base_recording, rec)
    out = tmp_path / "out"
    case.mutate(rec, out)
    before = snapshot(out)
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)}
    try:
        res = subprocess.run([sys.executable, "-m", "p2ag.cli", "run", "--realsense-file", str(rec), "--out", str(out), *RUN,
                              "--all-frames"], capture_output=True, text=True, timeout=LIMIT_S, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{case.id}: no answer within {LIMIT_S} s")
    names = sorted(p.stem for p in out.glob("[0-9]*.json")) if res.returncode == 0 else []
    judge(case, res.returncode, res.stderr, before, out, names)
