"""Speed of the classical segmenter and of per-view measurement on 640x480 frames.

    .venv/bin/python benchmarks/bench_classical.py [--repeats 5]

Frames: the project's synthetic RGB-D scenes (always) and Laboro greenhouse photos resized to
640x480 (when ../shared/data is present). Writes the "Classical segmenter" section of
docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

from p2ag.geometry.measure import measure  # noqa: E402
from p2ag.io.frames import read_rgb  # noqa: E402
from p2ag.segmentation.classical import ClassicalSegmenter  # noqa: E402
from p2ag.synthetic import example_scene  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def time_it(fn, repeats: int) -> float:
    fn()  # warm-up
    samples = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per image (median taken)")
    ap.add_argument("--photos", type=int, default=20, help="how many Laboro photos to time")
    args = ap.parse_args()
    cv2.setNumThreads(2)
    seg = ClassicalSegmenter()
    rows = []
    synth_seg, synth_meas = [], []
    for seed in range(5):
        frame, _, _ = example_scene(seed)
        synth_seg.append(time_it(lambda: seg.segment(frame.rgb), args.repeats))
        inst = seg.segment(frame.rgb)
        synth_meas.append(time_it(lambda: measure(inst, frame.depth_m, frame.camera, frame.T_base_cam), args.repeats))
    rows.append(("synthetic RGB-D scenes (5)", 1000 * statistics.median(synth_seg), 1000 * statistics.median(synth_meas)))
    ann = SHARED / "laboro-tomato" / "train" / "annotations.json"
    if ann.is_file():
        images = json.loads(ann.read_text())["images"][: args.photos]
        photo_seg = []
        for img in images:
            rgb = read_rgb(ann.parent / "images" / img["file_name"])
            h, w = rgb.shape[:2]
            rgb = cv2.resize(rgb, (640, 480) if w >= h else (480, 640), interpolation=cv2.INTER_AREA)
            photo_seg.append(time_it(lambda: seg.segment(rgb), args.repeats))
        rows.append((f"Laboro photos resized to 640x480 ({len(images)})", 1000 * statistics.median(photo_seg), None))
    lines = [machine_line(), "", "`benchmarks/bench_classical.py`: median wall time per 640x480 frame, OpenCV with 2 threads.", "",
             "| frames | segmentation (ms) | measurement of all fruit (ms) |", "|---|---|---|"]
    for name, s, m in rows:
        lines.append(f"| {name} | {s:.1f} | {'-' if m is None else f'{m:.1f}'} |")
    update_section("Classical segmenter", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
