"""Compute the fruit colour statistics stored in :mod:`p2ag.sim.plant` from Laboro masks.

Run ``python -m p2ag.sim.colour_stats [/work/shared/data/laboro-tomato/train]``. For every
annotated fruit it takes the pixels inside the polygon mask (eroded by 2 px to drop the
boundary), converts them to HSV (OpenCV: H in [0, 180), S and V in [0, 255]), and records the
median of each; then per class (fully_ripened / half_ripened / green, both sizes pooled) it
prints the mean and standard deviation of those medians, and the mean within-fruit spread.
Hue is handled circularly (red wraps around 0).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils


def main(root: str = "/work/shared/data/laboro-tomato/train") -> None:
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
            m = cv2.erode(m.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            if m.sum() < 50:
                continue
            px = hsv[m].astype(np.float64)
            ang = px[:, 0] * (2 * np.pi / 180.0)
            hue = (np.degrees(np.arctan2(np.sin(ang).mean(), np.cos(ang).mean())) / 2.0) % 180.0
            cls = cats[a["category_id"]].split("_", 1)[1]
            stats.setdefault(cls, []).append((hue, np.median(px[:, 1]), np.median(px[:, 2]), px[:, 1].std(), px[:, 2].std()))
    for cls, rows in sorted(stats.items()):
        r = np.array(rows)
        hue = r[:, 0].copy()
        hue[hue > 120] -= 180.0  # circular: reds near 180 become small negatives
        print(f"{cls}: n={len(r)} hue {hue.mean():.1f}+-{hue.std():.1f}  sat {r[:,1].mean():.1f}+-{r[:,1].std():.1f}  "
              f"val {r[:,2].mean():.1f}+-{r[:,2].std():.1f}  within-fruit sat sd {r[:,3].mean():.1f} val sd {r[:,4].mean():.1f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
