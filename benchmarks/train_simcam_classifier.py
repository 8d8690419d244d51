"""Calibrate the ripeness classifier for the simulated robot's camera: src/p2ag/models/ripeness_simcam_lr.npz.

The harvest loop classifies the crops that its own segmenter cuts, under the simulator's light.
This script does what a harvester team would do for its own robot: it takes views from the
robot's camera (quarter-sphere stops of simulated plants that no harvest evaluation uses), runs
the shipped segmenter on them, keeps each predicted mask that overlaps a labelled fruit (IoU >= 0.5)
with that fruit's class, and trains the logistic regression on those crops together with the
labelled masks themselves and the shipped training photos. It then compares the result with the
shipped classifier on held-out simulated views (other plants), cut by the same segmenter.

    .venv/bin/python benchmarks/train_simcam_classifier.py [--train runs/simcam_train_7200] [--val runs/simcam_val_9200]
        [--test runs/simcam_test_9600] [--plants-note "..."] [--no-train]

``--train`` takes several folders (their crops are pooled). ``--ripe-share S`` teaches ripe only on
simulated fruit of a coloured share of at least S (a ripe fruit under S, by Laboro's 0.90 cut, is
taught as half-ripe; Laboro's own crops keep their labels): the candidate of 2026-12-24 (not shipped)
used 0.95 (the model card has its recipe). ``--features`` names another feature set (default ``colour_texture``).

``--test`` names a third folder of other plants, used for nothing else: the per-class confusion of
both models on it (the segmenter's masks and the labelled masks), the ripe / half-ripe errors on
their own, is printed and written to the section "Classifier for the simulated camera" of
docs/RESULTS.md (``--no-train`` evaluates the model already at ``--out``; ``--section`` names another section, for a
model that is not shipped). ``--train`` may also be a folder of ``benchmarks/simcam_harvest_views.py``
(harvest-generator plants seen from the quarter sphere and the confirming look's close-ups).

Make the folders first (the seeds name the plants; evaluation plants are harvest seeds 0.., a
different generator):

    p2ag simulate --out runs/simcam_train_7200 --plants 40 --seed 7200 --radius 0.45 --no-camera-effects
    p2ag simulate --out runs/simcam_val_9200 --plants 10 --seed 9200 --radius 0.45 --no-camera-effects
    p2ag simulate --out runs/simcam_test_9600 --plants 20 --seed 9600 --radius 0.45 --no-camera-effects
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
                             "fruit_id": gts[j].get("fruit_id"), "segmentation": rle,
                             **({"coloured_share": gts[j]["coloured_share"]} if "coloured_share" in gts[j] else {}), "area": float(mask_utils.area(rle)),
                             "bbox": [float(x) for x in mask_utils.toBbox(rle)], "iscrowd": 0})
    out.write_text(json.dumps({"images": coco["images"], "annotations": anns, "categories": coco["categories"]}))
    return {"images": len(coco["images"]), "predicted": n_pred, "matched": len(anns), "labelled": len(coco["annotations"])}


def fruit_shares(folder: Path) -> dict[int, float]:
    """Each simulated fruit's coloured share by fruit id (``ground_truth.json`` of a ``p2ag simulate``
    folder, whose ids are unique; a folder without one has the share on each annotation)."""
    path = folder / "ground_truth.json"
    if not path.is_file():
        return {}
    return {int(f["id"]): float(f["coloured_share"]) for f in json.loads(path.read_text())["fruits"]}


def relabel_ripe(ann_path: Path, shares: dict[int, float], ripe_share: float, out: Path) -> dict:
    """A copy of the COCO file ``ann_path`` in which a ripe fruit whose coloured share is under
    ``ripe_share`` is labelled half-ripe (the model is taught "clearly ripe" rather than Laboro's
    0.90 cut); annotations without a fruit id keep their class."""
    coco = json.loads(ann_path.read_text())
    ids = {c["name"]: c["id"] for c in coco["categories"]}
    n = 0
    for a in coco["annotations"]:
        fid = a.get("fruit_id")
        share = a.get("coloured_share", shares.get(int(fid), 1.0) if fid is not None else 1.0)
        if a["category_id"] == ids["ripe"] and share < ripe_share:
            a["category_id"] = ids["half_ripe"]
            n += 1
    out.write_text(json.dumps(coco))
    return {"relabelled": n, "annotations": len(coco["annotations"])}


def p2ag(*args: str) -> str:
    res = subprocess.run([sys.executable, "-m", "p2ag.cli", *args], capture_output=True, text=True, cwd=ROOT)
    if res.returncode:
        raise SystemExit(res.stderr)
    return res.stderr.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", type=Path, nargs="+", default=[ROOT / "runs/simcam_train_7200"],
                    help="one or more training folders (their crops are pooled)")
    ap.add_argument("--val", type=Path, default=ROOT / "runs/simcam_val_9200")
    ap.add_argument("--out", type=Path, default=ROOT / "src/p2ag/models/ripeness_simcam_lr.npz")
    ap.add_argument("--C", default="10")
    ap.add_argument("--features", default="colour_texture", help="the feature set (p2ag.classification.features)")
    ap.add_argument("--ripe-share", type=float, default=None,
                    help="train ripe only on simulated fruit of at least this coloured share (others: half-ripe)")
    ap.add_argument("--test", type=Path, default=None, help="held-out folder: confusion tables into docs/RESULTS.md")
    ap.add_argument("--no-train", action="store_true", help="evaluate the model at --out on --test only")
    ap.add_argument("--compare", nargs="*", type=Path, default=[], help="more model files to tabulate on --test")
    ap.add_argument("--note", default="", help="a sentence added to the RESULTS section (what the folders are)")
    ap.add_argument("--section", default="Classifier for the simulated camera",
                    help="the docs/RESULTS.md section the --test tables go to (another one for a model that is not shipped)")
    args = ap.parse_args()
    if args.no_train:
        return test_tables(args.test, args.out, args.note, args.compare, args.section) if args.test else 0
    report = {}
    for name, folder in [*(("train", t) for t in args.train), ("val", args.val)]:
        report[name] = pipeline_mask_annotations(folder, folder / "annotations_pipeline_masks.json")
        print(name, folder.name, report[name], flush=True)
    d = ROOT.parent / "shared" / "data"
    data = []
    for t in args.train:
        names = ("annotations_pipeline_masks.json", "annotations.json")
        if args.ripe_share is not None:
            shares = fruit_shares(t)
            relabelled = []
            for nm in names:
                out_nm = nm.replace(".json", f"_ripe{args.ripe_share:g}.json")
                print(t.name, nm, relabel_ripe(t / nm, shares, args.ripe_share, t / out_nm), flush=True)
                relabelled.append(out_nm)
            names = tuple(relabelled)
        data += [x for nm in names for x in ("--data-whole", f"{t}/{nm}:{t}")]
    lab = d / "laboro-tomato"
    if lab.is_dir():
        data += ["--data", f"{lab}/train/annotations.json:{lab}/train/images"]
    print(p2ag("train", "classifier", "--model", "lr", "--C", args.C, "--features", args.features, "--split", "train", *data,
               "--out", str(args.out)))
    v = args.val
    for model in (str(args.out), "lr"):
        for ann in ("annotations_pipeline_masks.json", "annotations.json"):
            out = ROOT / "out" / f"simcam_eval_{Path(model).stem}_{ann.split('.')[0]}.json"
            out.parent.mkdir(exist_ok=True)
            print(model, ann, p2ag("eval", "classification", "--images", str(v), "--annotations", str(v / ann),
                                   "--model", model, "--out", str(out)))
    if args.test:
        return test_tables(args.test, args.out, args.note, args.compare, args.section)
    return 0


def confusion_lines(rep: dict, name: str) -> list[str]:
    """A markdown confusion table (rows: true class, columns: predicted) and the ripe / half-ripe errors."""
    m = next(iter(rep["models"].values()))
    labels, conf = m["labels"], np.array(m["confusion"])
    r, h = labels.index("ripe"), labels.index("half_ripe")
    lines = [f"{name}: accuracy {m['accuracy']:.3f}, macro-F1 {m['macro_f1']:.3f}; half-ripe called ripe "
             f"{conf[h, r]} / {conf[h].sum()}, ripe called half-ripe {conf[r, h]} / {conf[r].sum()}.", "",
             "| true \\ predicted | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    lines += [f"| {lab} | " + " | ".join(str(int(x)) for x in conf[i]) + " |" for i, lab in enumerate(labels) if conf[i].sum()]
    return lines + [""]


def test_tables(test: Path, model_path: Path, note: str, compare: list[Path] = (),
                section: str = "Classifier for the simulated camera") -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from results_md import machine_line, update_section

    if not (test / "annotations_pipeline_masks.json").exists():
        print("test", pipeline_mask_annotations(test, test / "annotations_pipeline_masks.json"), flush=True)
    info = json.loads((test / "annotations.json").read_text()).get("info", {})
    views = ("views as the harvest loop takes them (`benchmarks/simcam_harvest_views.py`: harvest-generator plants, the "
             f"quarter sphere at 0.45 m and the confirming look's close-ups, {info.get('views')})"
             if "simcam_harvest_views" in str(info.get("description")) else
             "quarter-sphere views at radius 0.45 m without camera effects")
    body = [machine_line() + " The 2 cores were shared with other jobs.", "",
            f"`benchmarks/train_simcam_classifier.py --test {test.relative_to(ROOT) if test.is_relative_to(ROOT) else test}`: "
            "the classifier for the simulated camera against the shipped `ripeness_lr.npz` on held-out simulated plants "
            "(used for neither training nor validation), " + views + "; "
            "crops cut by the shipped YOLACT (each mask that overlaps a labelled fruit with IoU >= 0.5 takes that "
            "fruit's class) and the labelled masks themselves. " + note, ""]
    for k, model in enumerate((str(model_path), "lr", *map(str, compare))):
        for ann in ("annotations_pipeline_masks.json", "annotations.json"):
            out = ROOT / "out" / f"simcam_test{k}_{Path(model).stem}_{ann.split('.')[0]}.json"
            out.parent.mkdir(exist_ok=True)
            print(model, ann, p2ag("eval", "classification", "--images", str(test), "--annotations", str(test / ann),
                                   "--model", model, "--out", str(out)), flush=True)
            rep = json.loads(out.read_text())
            label = Path(model).name if k < 2 else f"{Path(model).name} (compared: {model})"
            body += confusion_lines(rep, f"**{label}**, {'segmenter masks' if 'pipeline' in ann else 'labelled masks'}")
    text = "\n".join(body)
    print(text)
    update_section(section, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
