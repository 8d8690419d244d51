"""YOLACT under purple LED grow light: the segmenter's input corrected when the scene is purple.

    .venv/bin/python benchmarks/bench_purple_balance.py [--threads 2]

``p2ag.colour.balance_purple_scene`` corrects the network's input (after the resize) by the grey-world
gains raised to a weight that grows with the scene's grey-world log(B/G) between the bounds of
``p2ag.colour.PURPLE_SCENE``; a scene greener than it is blue passes untouched. For the shipped
float and int8 files, at the AP setting (score 0.05, up to 100 masks), class-agnostic COCO AP:

- the eight plant-factory photos (``tomato-plant-factory-calib``, purple LED light, boxes only). The
  bounds were chosen on them and on the Laboro val photos under the simulated ``led_purple`` light:
  these are TUNING figures; the 64 held-out photos of the same plant factory are not here;
- Laboro val untouched and under the fixed casts of ``p2ag.colour.ILLUMINANTS``;
- simulated plants never trained or tuned on (``runs/sim_seg_val``, seed 9100).

Rows: ``off`` (the input as it is), ``always grey world`` (the full grey-world correction on every
photo, for comparison) and ``purple gate`` (the shipped rule). Also the range of the grey-world
log(B/G) per data set, which sets the bounds. Writes the section "Segmentation under purple LED light:
the input corrected (YOLACT)" of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mask_rescore import MODELS, ROOT, SHARED  # noqa: E402  (the two shipped files)
from results_md import machine_line, update_section  # noqa: E402

SECTION = "Segmentation under purple LED light: the input corrected (YOLACT)"
#: scored on the plant-factory photos only: the other shipped YOLACT (README, "Calibrating to your own greenhouse")
EXTRA = {"EfficientNet-Lite0 (yolact_effl0.onnx)": ROOT / "src/p2ag/models/yolact_effl0.onnx"}
CASTS = ("none", "led_purple", "led_pink", "warm_3000k", "cool_7500k", "green_canopy", "dim")


def photo_sets() -> dict[str, tuple[Path, list[dict], dict]]:
    from p2ag.io.splits import laboro_split
    from p2ag.segmentation.yolact.data import read_coco

    lab = SHARED / "laboro-tomato" / "train"
    gt = read_coco(lab / "annotations.json")
    sim = ROOT / "runs" / "sim_seg_val"
    if not (sim / "annotations.json").exists():
        subprocess.run([sys.executable, "-m", "p2ag.cli", "simulate", "--out", str(sim), "--plants", "6", "--seed", "9100",
                        "--overwrite"], check=True)
    pf = SHARED / "tomato-plant-factory-calib"
    sgt, pgt = read_coco(sim / "annotations.json"), read_coco(pf / "annotations.json")
    return {"plant factory, 8 photos (tuning; boxes only)": (pf / "images", pgt["images"], pgt),
            "Laboro val": (lab / "images", [im for im in gt["images"] if laboro_split(im["file_name"]) == "val"], gt),
            "simulated plants, seed 9100 (held out)": (sim, sgt["images"], sgt)}


def log_bg_range(folder: Path, names: list[str]) -> tuple[float, float, float]:
    from p2ag.colour import estimate_light
    from p2ag.segmentation.yolact.data import read_rgb

    v = []
    for n in names:
        est = estimate_light(read_rgb(folder / n), "grey_world")
        if est is not None:
            v.append(float(np.log(est[2] / est[1])))
    return min(v), float(np.median(v)), max(v)


def main() -> None:
    from p2ag.colour import ILLUMINANTS, PURPLE_SCENE, apply_gains, apply_illuminant, balance_gains
    from p2ag.metrics.coco import coco_ap
    from p2ag.segmentation.yolact.data import read_coco, read_rgb
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    load = os.getloadavg()[1]
    sets = photo_sets()

    def always(rgb):
        g = balance_gains(rgb, "grey_world")
        return rgb if g is None else apply_gains(rgb, g)

    rows = []
    for mname, path in {**MODELS, **EXTRA}.items():
        seg = {k: YolactOnnxSegmenter(path, threads=args.threads, score_threshold=0.05, purple_balance=k == "purple gate")
               for k in ("off", "purple gate")}
        for dname, (folder, images, gt) in sets.items():
            if mname in EXTRA and not dname.startswith("plant factory"):
                continue
            casts = CASTS if dname == "Laboro val" else ("none",)
            photos = {im["id"]: read_rgb(folder / im["file_name"]) for im in images}
            for cast in casts:
                imgs = photos if cast == "none" else {i: apply_illuminant(v, ILLUMINANTS[cast]) for i, v in photos.items()}
                cells = {}
                for variant in ("off", "always grey world", "purple gate"):
                    s = seg["off"] if variant != "purple gate" else seg["purple gate"]
                    pre = always if variant == "always grey world" else (lambda x: x)
                    preds = {i: s.segment(pre(rgb)) for i, rgb in imgs.items()}
                    cells[variant] = coco_ap(gt, preds, list(imgs))
                    print(mname, dname, cast, variant, cells[variant], flush=True)
                key = "box_ap50" if cells["off"]["mask_ap"] is None else "mask_ap"
                rows.append(f"| {mname} | {dname} | {cast} | {'box AP50' if key == 'box_ap50' else 'mask AP'} | "
                            + " | ".join(f"{cells[v][key]:.3f}" for v in ("off", "always grey world", "purple gate")) + " |")
    ranges = []
    lab = SHARED / "laboro-tomato"
    for name, folder, ann in (("Laboro train (train + val split)", lab / "train" / "images", lab / "train" / "annotations.json"),
                              ("Laboro extra-640", lab / "extra-640" / "images", lab / "extra-640" / "annotations.json"),
                              ("plant factory, 8 photos", SHARED / "tomato-plant-factory-calib" / "images",
                               SHARED / "tomato-plant-factory-calib" / "annotations.json"),
                              ("simulated plants, seed 9100", ROOT / "runs" / "sim_seg_val", ROOT / "runs" / "sim_seg_val" / "annotations.json")):
        lo, med, hi = log_bg_range(folder, [im["file_name"] for im in read_coco(ann)["images"]])
        ranges.append(f"| {name} | {lo:.2f} | {med:.2f} | {hi:.2f} |")
    body = [f"{machine_line()} Load average {load:.1f} (5 min) at the start.",
            "`benchmarks/bench_purple_balance.py`: the shipped files at the AP setting (score 0.05, up to 100 masks), "
            "class-agnostic COCO AP (pycocotools). *off*: the network's input as it is (before this change); *always grey "
            "world*: every photo corrected by its grey-world gains towards the Laboro light (for comparison); *purple gate*: "
            f"the shipped rule, the gains raised to a weight from 0 at a grey-world log(B/G) of {PURPLE_SCENE[0]} to 1 at "
            f"{PURPLE_SCENE[1]} (`p2ag.colour.PURPLE_SCENE`), applied to the resized input "
            "(`YolactOnnxSegmenter(purple_balance=True)`, the default; the simulated robot turns it off). The bounds were "
            "chosen on the eight plant-factory photos and Laboro val under `led_purple` (tuning); the simulated plants were "
            "not used for any choice.",
            "| model | data | cast | metric | off | always grey world | purple gate |\n|---|---|---|---|---|---|---|\n"
            + "\n".join(rows),
            "Grey-world log(B/G) of the whole photo (linear RGB) per data set, min / median / max: under white light and "
            "daylight a greenhouse is greener than it is blue; under the purple LED light its mean turns blue.\n\n"
            "| data | min | median | max |\n|---|---|---|---|\n" + "\n".join(ranges)]
    update_section(SECTION, "\n\n".join(body))
    print(f"updated {ROOT / 'docs' / 'RESULTS.md'}: {SECTION}")


if __name__ == "__main__":
    main()
