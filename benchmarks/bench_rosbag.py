"""Cost of the ROS bag and rerun edges of ``p2ag run`` on 640x480 RGB-D frames (no segmentation).

    .venv/bin/python benchmarks/bench_rosbag.py [--frames 60]

Frames: the project's synthetic RGB-D scene (rgb8 + 16UC1 + CameraInfo + TF, RealSense topics),
written as an MCAP and a sqlite3 bag. Measures milliseconds per frame to write the bag, to open it
(``BagFrames.open`` decodes and checks every message once), to load each frame again, to write the
``--out-bag`` detections and to log the ``--rerun`` view. Writes the "ROS bags and rerun" section of
docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

from p2ag.geometry.measure import measure  # noqa: E402
from p2ag.io.overlay import draw_overlay  # noqa: E402
from p2ag.io.rerun_log import RerunRecording  # noqa: E402
from p2ag.io.rosbag import BagFrames  # noqa: E402
from p2ag.io.rosbag_write import DetectionBagWriter, write_frames_bag  # noqa: E402
from p2ag.synthetic import example_scene  # noqa: E402
from p2ag.types import Instances  # noqa: E402


def per_frame_ms(fn, n: int) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1000.0 / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=60, help="frames in each bag")
    args = ap.parse_args()
    n = args.frames
    frame, _, ids = example_scene(0, 640, 480)
    masks = [ids == i for i in range(int(ids.max()) + 1)]
    inst = Instances.from_masks(masks)
    obs = measure(inst, frame.depth_m, frame.camera, frame.T_base_cam)
    overlay = draw_overlay(frame.rgb, obs, inst.masks)
    tmp = Path(tempfile.mkdtemp(prefix="bench_rosbag."))
    rows = []
    try:
        for storage in ("mcap", "sqlite3"):
            bag = tmp / storage
            w = per_frame_ms(lambda: write_frames_bag([frame] * n, bag, storage=storage), n)
            src: list[BagFrames] = []
            o = per_frame_ms(lambda: src.append(BagFrames.open(bag)), n)
            ld = per_frame_ms(lambda: [src[0].load(name) for name in src[0].names], n)
            src[0].close()
            size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
            rows.append(f"| {storage} | {w:.1f} | {o:.1f} | {ld:.1f} | {size_mb / n:.2f} |")

        def out_bag() -> None:
            with DetectionBagWriter(tmp / "det") as det:
                for i in range(n):
                    det.add(frame, obs, overlay, {"stamp_ns": i, "frame_id": "cam"})

        def rerun() -> None:
            with RerunRecording(tmp / "cycle.rrd") as rec:
                for _ in range(n):
                    rec.add(frame, obs)

        det_ms = per_frame_ms(out_bag, n)
        rr_ms = per_frame_ms(rerun, n)
        rrd_mb = (tmp / "cycle.rrd").stat().st_size / 1e6
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    body = "\n".join([
        machine_line(),
        "",
        f"`benchmarks/bench_rosbag.py --frames {n}`: 640x480 synthetic RGB-D frames on the RealSense topics "
        "(rgb8, 16UC1, CameraInfo, TF), milliseconds per frame, segmentation not included.",
        "",
        "| storage | write bag | open (decode + check all) | load frame | MB per frame |",
        "| --- | --- | --- | --- | --- |",
        *rows,
        "",
        f"`--out-bag` (4 topics, {len(obs)} fruit, overlay image): {det_ms:.1f} ms per frame. "
        f"`--rerun` (image, depth, back-projected points, fruits): {rr_ms:.1f} ms per frame, {rrd_mb / n:.2f} MB per frame.",
    ])
    update_section("ROS bags and rerun", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
