"""YOLACT mask re-scoring: class probability x maskness ** exponent, per exponent, model and data set.

    .venv/bin/python benchmarks/bench_mask_rescore.py [--exponents 0 0.5 1 2 4] [--threads 2]

For the shipped float and int8 files, each photo goes through the network once and its raw outputs
through ``p2ag.segmentation.yolact.postprocess.postprocess`` once per exponent (0 = the class
probability alone, as before re-scoring), at the AP setting (score 0.05, up to 100 masks), scored
class-agnostic with pycocotools as ``p2ag eval segmentation`` does:

- Laboro val (29 photos; the tuning split: the exponent is chosen here);
- simulated plants never trained or tuned on (``p2ag simulate --out runs/sim_seg_val --plants 6
  --seed 9100``, made here when missing);
- the eight plant-factory photos (``tomato-plant-factory-calib``, purple LED light, boxes only: box AP50).

It also checks, on Laboro val at each model's own threshold, that re-scoring keeps the same masks
(the threshold applies to the class probability). Writes the section "Segmentation: mask re-scoring
(YOLACT)" of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
SECTION = "Segmentation: mask re-scoring (YOLACT)"
MODELS = {"float (yolact_tomato.onnx)": ROOT / "src/p2ag/models/yolact_tomato.onnx",
          "int8 (yolact_tomato_int8.onnx, the default)": ROOT / "src/p2ag/models/yolact_tomato_int8.onnx"}


def datasets() -> dict[str, tuple[Path, Path, list]]:
    """name -> (image folder, annotations, image records)."""
    from p2ag.io.splits import laboro_split
    from p2ag.segmentation.yolact.data import read_coco

    out = {}
    lab = SHARED / "laboro-tomato" / "train"
    gt = read_coco(lab / "annotations.json")
    out["Laboro val (tuning)"] = (lab / "images", lab / "annotations.json",
                                  [im for im in gt["images"] if laboro_split(im["file_name"]) == "val"])
    sim = ROOT / "runs" / "sim_seg_val"
    if not (sim / "annotations.json").exists():
        subprocess.run([sys.executable, "-m", "p2ag.cli", "simulate", "--out", str(sim), "--plants", "6", "--seed", "9100",
                        "--overwrite"], check=True)
    out["simulated plants, seed 9100 (held out)"] = (sim, sim / "annotations.json", read_coco(sim / "annotations.json")["images"])
    pf = SHARED / "tomato-plant-factory-calib"
    if (pf / "annotations.json").exists():
        out["plant factory, 8 photos (boxes only)"] = (pf / "images", pf / "annotations.json",
                                                       read_coco(pf / "annotations.json")["images"])
    return out


def score(model: Path, name: str, data: tuple, exponents: list[float], threads: int) -> dict[float, dict]:
    from p2ag.metrics.coco import coco_ap
    from p2ag.segmentation.yolact.data import read_coco, read_rgb
    from p2ag.segmentation.yolact.postprocess import postprocess
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    images, ann, chosen = data
    gt = read_coco(ann)
    seg = YolactOnnxSegmenter(model, threads=threads, score_threshold=0.05)
    raw = {}
    for im in chosen:
        rgb = read_rgb(images / im["file_name"])
        raw[im["id"]] = (seg.raw(rgb), rgb.shape[:2])
    res = {}
    for e in exponents:
        preds = {i: postprocess(*o, seg.anchors, h, w, 0.05, seg.nms_iou, max_detections=100,
                                mask_threshold=seg.mask_threshold, mask_rescore=e) for i, (o, (h, w)) in raw.items()}
        res[e] = coco_ap(gt, preds, [im["id"] for im in chosen])
        print(f"{model.name} {name} exponent {e}: {res[e]}", flush=True)
    return res


def same_masks_at_runtime(model: Path, data: tuple, threads: int) -> tuple[int, int, bool]:
    """Masks at the model's threshold without and with re-scoring over ``data``, and whether they are the same."""
    from p2ag.segmentation.yolact.data import read_rgb
    from p2ag.segmentation.yolact.runtime import MASK_RESCORE, YolactOnnxSegmenter

    images, _, chosen = data
    a, b = YolactOnnxSegmenter(model, threads=threads, mask_rescore=0.0), YolactOnnxSegmenter(model, threads=threads)
    assert b.mask_rescore == MASK_RESCORE
    n0 = n1 = 0
    same = True
    for im in chosen:
        rgb = read_rgb(images / im["file_name"])
        x, y = a.segment(rgb), b.segment(rgb)
        n0, n1 = n0 + len(x), n1 + len(y)
        key = lambda inst: sorted(tuple(np.round(bx, 2)) for bx in inst.boxes)  # noqa: E731
        same = same and key(x) == key(y)
    return n0, n1, same


def fmt(v) -> str:
    return "-" if v is None or v < 0 else f"{v:.3f}"


def main() -> None:
    from p2ag.segmentation.yolact.runtime import MASK_RESCORE

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exponents", nargs="+", type=float, default=[0.0, 0.5, 1.0, 2.0, 4.0])
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    sets = datasets()
    load = os.getloadavg()[1]
    rows = []
    checks = []
    for mname, path in MODELS.items():
        for dname, data in sets.items():
            res = score(path, dname, data, args.exponents, args.threads)
            for e in args.exponents:
                r = res[e]
                rows.append(f"| {mname} | {dname} | {e:g}{' (shipped)' if e == MASK_RESCORE else ''} | "
                            f"{fmt(r['mask_ap'])} | {fmt(r['mask_ap50'])} | {fmt(r['mask_ap75'])} | {fmt(r['box_ap'])} | "
                            f"{fmt(r['box_ap50'])} |")
        n0, n1, same = same_masks_at_runtime(path, sets["Laboro val (tuning)"], args.threads)
        checks.append(f"{mname}: {n0} masks without re-scoring, {n1} with, {'the same boxes' if same else 'NOT the same boxes'}")
    body = [f"{machine_line()} Load average {load:.1f} (5 min) at the start.",
            "`benchmarks/bench_mask_rescore.py`: each photo through the network once, then "
            "`p2ag.segmentation.yolact.postprocess.postprocess` once per exponent at the AP setting (score 0.05, up to 100 "
            "masks), class-agnostic COCO AP (pycocotools). Score = class probability x maskness ** exponent (maskness: the "
            "mean sigmoid over the mask's on-pixels in its box, at the prototypes' resolution); exponent 0 is the class "
            "probability alone, as before. The exponent was chosen on Laboro val; the simulated plants (seed 9100) and the "
            "plant-factory photos were not used for any choice.",
            "| model | data | exponent | mask AP | mask AP50 | mask AP75 | box AP | box AP50 |\n|---|---|---|---|---|---|---|---|\n"
            + "\n".join(rows),
            "At the runtime threshold (Laboro val, each model's own score threshold, the threshold on the class probability): "
            + "; ".join(checks) + ". Re-scoring reorders and rescales the scores; it does not add or drop masks there.",
            f"Shipped: exponent {MASK_RESCORE:g} (`p2ag.segmentation.yolact.runtime.MASK_RESCORE`) for `p2ag run`, `batch`, the "
            "streams and `eval segmentation`; `p2ag plan` and the simulated robot keep the class probability as the score "
            "(`Pipeline.default(class_scores=True)`): the map's single-view rule (0.4) and the pick gate's single-view score "
            "(0.9) were tuned on it."]
    update_section(SECTION, "\n\n".join(body))
    print(f"updated {ROOT / 'docs' / 'RESULTS.md'}: {SECTION}")


if __name__ == "__main__":
    main()
