"""The simulated camera's ripeness classifiers on held-out simulated views, by the fruit's true
coloured share: where the ripe / half-ripe errors sit against Laboro's 0.90 cut.

    .venv/bin/python benchmarks/eval_simcam_share.py --test runs/simcam_test_9600 MODEL.npz [MODEL.npz ...]
        [--masks pipeline|labelled] [--markdown]

``--test`` is a ``p2ag simulate`` folder (classifier test seeds 9600..9619); the segmenter's masks
(``annotations_pipeline_masks.json``, made by ``benchmarks/train_simcam_classifier.py`` as for its
test tables, each mask with the class and fruit id of the labelled fruit it overlaps with IoU >= 0.5)
or the labelled masks. For each model: the 4-class confusion, half-ripe crops called ripe (argmax)
and with p_ripe >= 0.60 (the pick gate's fused cut) by share band, and ripe crops not called ripe by
share band.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
HALF_BANDS = ((0.30, 0.60), (0.60, 0.80), (0.80, 0.85), (0.85, 0.90))
RIPE_BANDS = ((0.90, 0.95), (0.95, 0.98), (0.98, 1.01))


def crops_by_image(folder: Path, ann_name: str):
    """(image file, masks (N, H, W), class names, shares) per image of a COCO file with fruit ids."""
    from pycocotools import mask as mask_utils

    coco = json.loads((folder / ann_name).read_text())
    names = {c["id"]: c["name"] for c in coco["categories"]}
    gt_path = folder / "ground_truth.json"  # p2ag simulate: unique fruit ids; simcam_harvest_views: the share on each annotation
    shares = ({int(f["id"]): float(f["coloured_share"]) for f in json.loads(gt_path.read_text())["fruits"]}
              if gt_path.is_file() else {})
    by_image: dict[int, list] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    for img in coco["images"]:
        anns = by_image.get(img["id"], [])
        if not anns:
            continue
        masks = np.stack([mask_utils.decode(a["segmentation"]).astype(bool) for a in anns])
        yield (folder / img["file_name"], masks, [names[a["category_id"]] for a in anns],
               [a.get("coloured_share", shares.get(int(a["fruit_id"])) if a.get("fruit_id") is not None else None) for a in anns])


def predictions(folder: Path, ann_name: str, models: list) -> tuple[list[str], list[float | None], list[np.ndarray]]:
    from p2ag.io.frames import read_rgb
    from p2ag.types import Instances

    cls_all, share_all, probs = [], [], [[] for _ in models]
    for path, masks, cls, shares in crops_by_image(folder, ann_name):
        rgb = read_rgb(path)
        boxes = []
        for m in masks:
            ys, xs = np.nonzero(m)
            boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
        inst = Instances(masks, np.asarray(boxes, np.float32), np.ones(len(masks), np.float32))
        for k, clf in enumerate(models):
            probs[k].append(clf.predict_proba(rgb, inst))
        cls_all += cls
        share_all += shares
    return cls_all, share_all, [np.concatenate(p) for p in probs]


def report(name: str, cls: list[str], shares: list, probs: np.ndarray) -> list[str]:
    from p2ag import LABELS

    cls_a = np.array(cls)
    sh = np.array([np.nan if s is None else s for s in shares])
    pred = np.array([LABELS[i] for i in probs.argmax(1)])
    p_ripe = probs[:, LABELS.index("ripe")]
    out = [f"**{name}**: accuracy {np.mean(pred == cls_a):.3f}", "",
           "| true \\ predicted | " + " | ".join(LABELS) + " |", "|---|" + "---|" * len(LABELS)]
    for lab in LABELS:
        row = cls_a == lab
        if row.any():
            out.append(f"| {lab} | " + " | ".join(str(int(np.sum(pred[row] == p))) for p in LABELS) + " |")
    out += ["", "| half-ripe share | crops | called ripe | p_ripe >= 0.60 |", "|---|---|---|---|"]
    for lo, hi in HALF_BANDS:
        b = (cls_a == "half_ripe") & (sh >= lo) & (sh < hi)
        out.append(f"| {lo:.2f}-{hi:.2f} | {b.sum()} | {np.sum(pred[b] == 'ripe')} | {np.sum(p_ripe[b] >= 0.6)} |")
    out += ["", "| ripe share | crops | not called ripe | p_ripe < 0.60 |", "|---|---|---|---|"]
    for lo, hi in RIPE_BANDS:
        b = (cls_a == "ripe") & (sh >= lo) & (sh < hi)
        out.append(f"| {lo:.2f}-{min(hi, 1.0):.2f} | {b.sum()} | {np.sum(pred[b] != 'ripe')} | {np.sum(p_ripe[b] < 0.6)} |")
    return out + [""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--test", type=Path, default=ROOT / "runs/simcam_test_9600")
    ap.add_argument("--masks", choices=("pipeline", "labelled"), default="pipeline")
    args = ap.parse_args()
    from p2ag.classification.model import RipenessClassifier

    for p in [args.test / "annotations.json", *args.models]:
        if not p.is_file():
            raise SystemExit(f"eval_simcam_share: {p}: no such file")
    ann = "annotations_pipeline_masks.json" if args.masks == "pipeline" else "annotations.json"
    if not (args.test / ann).is_file():
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from train_simcam_classifier import pipeline_mask_annotations

        print("test", pipeline_mask_annotations(args.test, args.test / ann), flush=True)
    models = [RipenessClassifier.load(p) for p in args.models]
    cls, shares, probs = predictions(args.test, ann, models)
    for path, pr in zip(args.models, probs):
        print("\n".join(report(f"{path.name}, {args.masks} masks", cls, shares, pr)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
