"""Does what is learnt from simulated images carry over to real greenhouse photos? A cheap probe.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim2real.py [--plants 6] [--pixels 30000]

A per-pixel fruit / not-fruit classifier (scikit-learn HistGradientBoosting on colour features:
RGB, HSV, Lab at the pixel and blurred over 7 px) is trained on (a) simulated images from
`p2ag simulate --viewpoints random`, (b) the Laboro photos of the project's train split, (c) both,
and scored on the Laboro photos of the project's validation split (p2ag.io.splits), resized to a
640 px long side: IoU and F1 of the fruit pixels, against Laboro's masks. Laboro labels only the
foreground fruit, so every model is penalised alike for background fruit it finds. This probes
colour and shading realism only (no shape, no context), far short of training YOLACT on the
simulator; it writes the "Simulator: sim-to-real probe" section of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from p2ag.io.coco import decode_segmentation  # noqa: E402
from p2ag.io.splits import laboro_split  # noqa: E402
from p2ag.sim.dataset import write_dataset  # noqa: E402

LABORO = Path(__file__).resolve().parents[2] / "shared" / "data" / "laboro-tomato" / "train"


def features(rgb: np.ndarray) -> np.ndarray:
    """(H*W, 18) float32 colour features of an RGB uint8 image."""
    img = rgb.astype(np.uint8)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(np.float32)
    ang = hsv[..., 0] * (np.pi / 90.0)
    hsv_f = np.dstack([np.cos(ang) * hsv[..., 1] / 255.0, np.sin(ang) * hsv[..., 1] / 255.0, hsv[..., 2] / 255.0])
    lab = cv2.cvtColor(img, cv2.COLOR_RGB2LAB).astype(np.float32) / 255.0
    base = np.dstack([img.astype(np.float32) / 255.0, hsv_f, lab])
    blur = cv2.blur(base, (7, 7))
    return np.dstack([base, blur]).reshape(-1, 18)


def sample(images, masks, n: int, rng: np.random.Generator):
    """Balanced sample of n pixels (half fruit) over the images."""
    xs, ys = [], []
    per = max(n // max(len(images), 1), 2)
    for img, m in zip(images, masks):
        f = features(img)
        lab = m.reshape(-1)
        pos, neg = np.flatnonzero(lab), np.flatnonzero(~lab)
        k = per // 2
        idx = np.concatenate([rng.choice(pos, min(k, pos.size), replace=False) if pos.size else np.zeros(0, int),
                              rng.choice(neg, min(k, neg.size), replace=False)])
        xs.append(f[idx])
        ys.append(lab[idx])
    return np.concatenate(xs), np.concatenate(ys)


def load_laboro(split: str, limit: int | None = None):
    coco = json.loads((LABORO / "annotations.json").read_text())
    by_img: dict[int, list] = {}
    for a in coco["annotations"]:
        by_img.setdefault(a["image_id"], []).append(a)
    images, masks = [], []
    for im in sorted(coco["images"], key=lambda i: i["file_name"]):
        if laboro_split(im["file_name"]) != split:
            continue
        bgr = cv2.imread(str(LABORO / "images" / im["file_name"]))
        if bgr is None:
            continue
        h, w = bgr.shape[:2]
        m = np.zeros((h, w), bool)
        for a in by_img.get(im["id"], []):
            m |= decode_segmentation(a["segmentation"], h, w).astype(bool)
        s = 640.0 / max(h, w)
        size = (int(round(w * s)), int(round(h * s)))
        images.append(cv2.cvtColor(cv2.resize(bgr, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB))
        masks.append(cv2.resize(m.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0)
        if limit and len(images) >= limit:
            break
    return images, masks


def load_sim(plants: int, seed: int):
    tmp = Path(tempfile.mkdtemp(prefix="sim2real_"))
    try:
        write_dataset(tmp / "s", plants=plants, seed=seed, viewpoints="random", views_per_plant=4, progress=False)
        images, masks = [], []
        for p in sorted((tmp / "s" / "rgb").glob("*.png")):
            images.append(cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB))
            masks.append(cv2.imread(str(tmp / "s" / "masks" / p.name), cv2.IMREAD_UNCHANGED) > 0)
        return images, masks
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def score(model, images, masks):
    inter = union = tp = fp = fn = 0
    for img, m in zip(images, masks):
        pred = model.predict(features(img)).reshape(m.shape).astype(bool)
        inter += np.count_nonzero(pred & m)
        union += np.count_nonzero(pred | m)
        tp += np.count_nonzero(pred & m)
        fp += np.count_nonzero(pred & ~m)
        fn += np.count_nonzero(~pred & m)
    return inter / max(union, 1), 2 * tp / max(2 * tp + fp + fn, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=6)
    ap.add_argument("--pixels", type=int, default=30000)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    if not LABORO.is_dir():
        sys.exit(f"{LABORO}: Laboro photos not found; this probe needs them")
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    sim_x, sim_y = sample(*load_sim(args.plants, args.seed), args.pixels, rng)
    tr_images, tr_masks = load_laboro("train")
    real_x, real_y = sample(tr_images, tr_masks, args.pixels, rng)
    del tr_images, tr_masks
    val_images, val_masks = load_laboro("val")
    rows, ious = [], []
    for name, (x, y) in {
        f"simulated only ({args.plants} plants x 4 random views)": (sim_x, sim_y),
        f"Laboro train split ({args.pixels} pixels)": (real_x, real_y),
        "both": (np.concatenate([sim_x, real_x]), np.concatenate([sim_y, real_y])),
    }.items():
        model = HistGradientBoostingClassifier(max_iter=150, random_state=0).fit(x, y)
        iou, f1 = score(model, val_images, val_masks)
        rows.append(f"| {name} | {iou:.3f} | {f1:.3f} |")
        ious.append(iou)
        print(rows[-1], flush=True)
    body = "\n".join([
        machine_line(),
        "",
        f"`benchmarks/bench_sim2real.py --plants {args.plants} --pixels {args.pixels}`: a per-pixel fruit classifier "
        "(HistGradientBoosting on 18 colour features) trained on each source, scored on the "
        f"{len(val_images)} Laboro photos of the validation split (640 px long side) against Laboro's fruit masks. "
        "Colour and shading only: a probe of the simulator's realism, not a segmenter.",
        "",
        "| trained on | fruit-pixel IoU | F1 |",
        "|---|---|---|",
        *rows,
        "",
        f"Run time {time.perf_counter() - t0:.0f} s.",
        "",
        f"Simulated images alone reach {ious[0] / ious[1]:.0%} of the real-trained IoU; adding them to the real pixels "
        f"{'raises' if ious[2] > ious[1] else 'lowers'} it ({ious[2]:.3f} against {ious[1]:.3f}). At the level of pixel colour "
        f"the simulator {'helps' if ious[2] > ious[1] else 'is not yet a useful complement to the Laboro photos'}; whether its "
        "shapes and masks help a YOLACT segmenter is not measured here.",
    ])
    print(body)
    if not args.no_write:
        update_section("Simulator: sim-to-real probe", body)


if __name__ == "__main__":
    main()
