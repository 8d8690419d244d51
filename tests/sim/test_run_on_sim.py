"""`p2ag run` on a simulated folder: the same code path as recorded data, checked against ground truth."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from .conftest import ray_ellipsoid_radial_distance


def _iou(a, b):
    x0, y0, x1, y1 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_p2ag_run_classical_locates_visible_fruit_within_5mm(sim_folder, tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "p2ag.cli", "run", "--frames", str(sim_folder), "--out", str(out),
                        "--segmenter", "classical", "--no-classifier", "--no-overlays"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    gt = json.loads((sim_folder / "ground_truth.json").read_text())
    wanted = matched = within = 0
    for name in gt["views"]:
        detections = json.loads((out / f"{name}.json").read_text())["fruits"]
        for fruit in gt["fruits"]:
            t = fruit["views"].get(name)
            if t is None or t["visible_fraction"] <= 0.7:
                continue
            wanted += 1
            best = max(detections, key=lambda d: _iou(d["bbox_xyxy"], t["bbox_xyxy"]), default=None)
            if best is None or _iou(best["bbox_xyxy"], t["bbox_xyxy"]) < 0.5 or best["xyz_base_m"] is None:
                continue
            matched += 1
            within += ray_ellipsoid_radial_distance(np.array(best["xyz_base_m"])[None], fruit)[0] < 5e-3
    assert wanted >= 8
    assert matched >= 0.4 * wanted  # the classical baseline misses some; those are not measured
    # a thin stem across a fruit's centroid can put the centroid depth on the stem (measured: 1 of 12)
    assert within >= 0.85 * matched
