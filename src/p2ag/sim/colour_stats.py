"""Compute the fruit colour statistics stored in :mod:`p2ag.sim.plant` from Laboro masks.

Run ``python -m p2ag.sim.colour_stats [/work/shared/data/laboro-tomato/train]``. For every
annotated fruit it takes the pixels inside the polygon mask (eroded by 2 px to drop the
boundary), converts them to HSV (OpenCV: H in [0, 180), S and V in [0, 255]), and records the
median of each; then per class (fully_ripened / half_ripened / green, both sizes pooled) it
prints the mean and standard deviation of those medians, and the mean within-fruit spread
(:func:`fruit_hsv` measures one fruit; ``benchmarks/bench_sim_ripening.py`` uses it for rendered fruit too).
Hue is handled circularly (red wraps around 0).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils


def fruit_hsv(hsv: np.ndarray, mask: np.ndarray, min_px: int = 50) -> tuple[float, ...] | None:
    """One fruit's colour in an OpenCV HSV image: (circular-mean hue, median saturation, median value,
    within-fruit sd of hue, saturation, value) over its ``mask`` eroded by 2 px; None under ``min_px``.
    Hue in OpenCV units (0-180); a red near 180 comes back as a small negative number."""
    m = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    if m.sum() < min_px:
        return None
    px = hsv[m].astype(np.float64)
    ang = px[:, 0] * (2 * np.pi / 180.0)
    mean_ang = np.arctan2(np.sin(ang).mean(), np.cos(ang).mean())
    hue = (np.degrees(mean_ang) / 2.0) % 180.0
    dev = np.angle(np.exp(1j * (ang - mean_ang)))  # each pixel's hue from the mean, wrapped to (-pi, pi]
    hue_sd = float(np.degrees(dev).std() / 2.0)
    return (hue - 180.0 if hue > 120 else hue, float(np.median(px[:, 1])), float(np.median(px[:, 2])), hue_sd,
            float(px[:, 1].std()), float(px[:, 2].std()))


def laboro_fruit_hsv(root: str | Path = "/work/shared/data/laboro-tomato/train") -> dict[str, np.ndarray]:
    """:func:`fruit_hsv` of every annotated fruit of a Laboro split, per class (fully_ripened,
    half_ripened, green; both sizes pooled): class -> (n, 6) array."""
    root_p = Path(root)
    coco = json.loads((root_p / "annotations.json").read_text())
    cats = {c["id"]: c["name"] for c in coco["categories"]}
    images = {im["id"]: im for im in coco["images"]}
    by_image: dict[int, list] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    stats: dict[str, list] = {}
    for img_id, anns in by_image.items():
        im = images[img_id]
        bgr = cv2.imread(str(root_p / "images" / im["file_name"]))
        if bgr is None:
            continue
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        h, w = hsv.shape[:2]
        for a in anns:
            seg = a["segmentation"]
            rles = mask_utils.frPyObjects(seg, h, w) if isinstance(seg, list) else [seg]
            m = mask_utils.decode(mask_utils.merge(rles) if isinstance(rles, list) else rles)
            row = fruit_hsv(hsv, m > 0)
            if row is not None:
                stats.setdefault(cats[a["category_id"]].split("_", 1)[1], []).append(row)
    return {k: np.array(v) for k, v in stats.items()}


def main(root: str = "/work/shared/data/laboro-tomato/train") -> None:
    for cls, r in sorted(laboro_fruit_hsv(root).items()):
        print(f"{cls}: n={len(r)} hue {r[:, 0].mean():.1f}+-{r[:, 0].std():.1f}  sat {r[:,1].mean():.1f}+-{r[:,1].std():.1f}  "
              f"val {r[:,2].mean():.1f}+-{r[:,2].std():.1f}  within-fruit hue sd {r[:, 3].mean():.1f} sat sd {r[:,4].mean():.1f} "
              f"val sd {r[:,5].mean():.1f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
