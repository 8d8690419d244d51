"""Calibrate the ripeness classifier for the simulated robot's camera: src/p2ag/models/ripeness_simcam_lr.npz.

The harvest loop classifies the crops that its own segmenter cuts, under the simulator's light.
This script does what a harvester team would do for its own robot: it takes views from the
robot's camera (quarter-sphere stops of simulated plants that no harvest evaluation uses), runs
the shipped segmenter on them, keeps each predicted mask that overlaps a labelled fruit (IoU >= 0.5)
with that fruit's class, and trains the logistic regression on those crops together with the
labelled masks themselves and the shipped training photos. It then compares the result with the
shipped classifier on held-out simulated views (other plants), cut by the same segmenter.

    .venv/bin/python benchmarks/train_simcam_classifier.py [--train runs/simcam_train_7200] [--val runs/simcam_val_9200]

Make the folders first (the seeds name the plants; evaluation plants are harvest seeds 0.., a
different generator):

    p2ag simulate --out runs/simcam_train_7200 --plants 80 --seed 7200 --radius 0.45 --no-camera-effects
    p2ag simulate --out runs/simcam_val_9200 --plants 20 --seed 9200 --radius 0.45 --no-camera-effects
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]


def pipeline_mask_annotations(folder: Path, out: Path) -> dict:
    """A COCO file of the segmenter's masks on ``folder``'s images, each with the class of the
    labelled fruit it overlaps (IoU >= 0.5); unmatched masks are left out."""
    from pycocotools import mask as mask_utils

    from p2ag.io.frames import read_rgb
    from p2ag.segmentation import make_segmenter

    seg = make_segmenter("yolact", threads=2)
    coco = json.loads((folder / "annotations.json").read_text())
    by_image: dict[int, list] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    anns, n_pred = [], 0
    for img in coco["images"]:
        rgb = read_rgb(folder / img["file_name"])
        inst = seg.segment(rgb)
        n_pred += len(inst)
        gts = by_image.get(img["id"], [])
        if not len(inst) or not gts:
            continue
        gt_rles = [a["segmentation"] for a in gts]
        pred_rles = [mask_utils.encode(np.asfortranarray(m.astype(np.uint8))) for m in inst.masks]
        iou = mask_utils.iou(pred_rles, gt_rles, [0] * len(gt_rles))
        for k, rle in enumerate(pred_rles):
            j = int(np.argmax(iou[k]))
            if iou[k, j] >= 0.5:
                rle = {"size": rle["size"], "counts": rle["counts"].decode()}
                anns.append({"id": len(anns) + 1, "image_id": img["id"], "category_id": gts[j]["category_id"],
                             "segmentation": rle, "area": float(mask_utils.area(rle)),
                             "bbox": [float(x) for x in mask_utils.toBbox(rle)], "iscrowd": 0})
    out.write_text(json.dumps({"images": coco["images"], "annotations": anns, "categories": coco["categories"]}))
    return {"images": len(coco["images"]), "predicted": n_pred, "matched": len(anns), "labelled": len(coco["annotations"])}


def p2ag(*args: str) -> str:
    res = subprocess.run([sys.executable, "-m", "p2ag.cli", *args], capture_output=True, text=True, cwd=ROOT)
    if res.returncode:
        raise SystemExit(res.stderr)
    return res.stderr.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", type=Path, default=ROOT / "runs/simcam_train_7200")
    ap.add_argument("--val", type=Path, default=ROOT / "runs/simcam_val_9200")
    ap.add_argument("--out", type=Path, default=ROOT / "src/p2ag/models/ripeness_simcam_lr.npz")
    ap.add_argument("--C", default="10")
    args = ap.parse_args()
    report = {}
    for name, folder in (("train", args.train), ("val", args.val)):
        report[name] = pipeline_mask_annotations(folder, folder / "annotations_pipeline_masks.json")
        print(name, report[name], flush=True)
    d = ROOT.parent / "shared" / "data"
    t = args.train
    data = ["--data-whole", f"{t}/annotations_pipeline_masks.json:{t}", "--data-whole", f"{t}/annotations.json:{t}"]
    lab = d / "laboro-tomato"
    if lab.is_dir():
        data += ["--data", f"{lab}/train/annotations.json:{lab}/train/images"]
    print(p2ag("train", "classifier", "--model", "lr", "--C", args.C, "--split", "train", *data, "--out", str(args.out)))
    v = args.val
    for model in (str(args.out), "lr"):
        for ann in ("annotations_pipeline_masks.json", "annotations.json"):
            out = ROOT / "out" / f"simcam_eval_{Path(model).stem}_{ann.split('.')[0]}.json"
            out.parent.mkdir(exist_ok=True)
            print(model, ann, p2ag("eval", "classification", "--images", str(v), "--annotations", str(v / ann),
                                   "--model", model, "--out", str(out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
