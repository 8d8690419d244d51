"""Training views for the simulated camera's classifier, taken the way the harvest loop looks.

``p2ag simulate`` draws its plants from a dataset seed (another generator than `p2ag eval harvest`'s
plant seeds) and takes the quarter sphere only. The harvest loop sees its fruit from the quarter
sphere of ``HarvestConfig.view_radius_m`` (left, centre, right, top) and then, before each grasp, from
the confirming look: from just behind the pre-grasp pose, about ``standoff + radius + look_back`` in
front of the fruit, straight at it (level, or tilted along the cone of approaches). This script writes
a frame folder of both kinds of view of harvest-generator plants (``generate_plant(seed)``, the scene
seeded alike, the robot's own camera, depth sensor and light), with a COCO file of the labelled masks
(each visible fruit's class as the simulator defines it: Laboro's cut of its coloured share), which
``benchmarks/train_simcam_classifier.py --train`` reads like a ``p2ag simulate`` folder.

    .venv/bin/python benchmarks/simcam_harvest_views.py --seed 8700 --plants 100 --out runs/simcam_harvest_8700
        [--close-ups 6]

Close-ups: per plant every ripe and half-ripe fruit and up to ``--close-ups`` others (green, rotten),
each from one of the directions the loop approaches from (horizontal radial, or tilted +-30 degrees),
chosen by the plant's stream. Seeds must lie outside every tuning and held-out range of the project
(harvest 200..259 and 4000..4019, pick-model 1000..1059, viewpoints 2200..2249 and 6000..,
classifier test 9600..); the script refuses those, except 9600..9699 with ``--test-set`` (the held-out
test views of the classifier).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
#: seed ranges that are tuning or held-out data elsewhere in the project (docs/RESULTS.md)
RESERVED = ((200, 260), (4000, 4020), (1000, 1060), (2200, 2250), (6000, 7000), (9600, 9700))
MIN_AREA_PX = 100
LOOK_BACK_M = 0.08  # p2ag.harvest.confirm.ConfirmingLook's default
TILTS_DEG = (0.0, 0.0, 30.0, -30.0)


def check_seeds(seed: int, plants: int) -> None:
    for lo, hi in RESERVED:
        if seed < hi and seed + plants > lo:
            raise SystemExit(f"simcam_harvest_views: seeds {seed}..{seed + plants - 1} overlap the reserved range {lo}..{hi - 1}")


def close_up_pose(centre: np.ndarray, plant_axis_xy: np.ndarray, radius: float, standoff: float, tilt_deg: float) -> np.ndarray:
    """The camera where the confirming look stands for an approach from the plant's outside
    (horizontal radial direction, tilted by ``tilt_deg``: positive from below), looking at the fruit."""
    from p2ag.mapping.viewpoints import look_from

    out = np.array([centre[0] - plant_axis_xy[0], centre[1] - plant_axis_xy[1], 0.0])
    n = np.linalg.norm(out)
    out = out / n if n > 1e-6 else np.array([-1.0, 0.0, 0.0])
    t = math.radians(tilt_deg)
    back = out * math.cos(t) - np.array([0.0, 0.0, 1.0]) * math.sin(t)  # from the fruit towards the camera
    eye = centre + back * (standoff + radius + LOOK_BACK_M)
    return look_from(eye, centre)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=8700)
    ap.add_argument("--plants", type=int, default=100)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--close-ups", type=int, default=6, help="close-ups per plant of fruit that are neither ripe nor half-ripe")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--test-set", action="store_true", help="the classifier's test plants: seeds 9600.. only")
    args = ap.parse_args()
    if args.test_set:
        if not (9600 <= args.seed and args.seed + args.plants <= 9700):
            raise SystemExit("simcam_harvest_views: --test-set takes seeds 9600..9699 only")
    else:
        check_seeds(args.seed, args.plants)
    from p2ag.io.atomic import write_image
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.config import HarvestConfig
    from p2ag.sim.dataset import _coco_rle
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld
    from p2ag.choices import LABELS

    if args.out.exists():
        if not args.overwrite:
            raise SystemExit(f"{args.out}: exists (give --overwrite)")
        shutil.rmtree(args.out)
    (args.out / "rgb").mkdir(parents=True)
    cfg = HarvestConfig()
    categories = [{"id": i + 1, "name": c, "supercategory": "tomato"} for i, c in enumerate(LABELS)]
    cat_id = {c["name"]: c["id"] for c in categories}
    images, anns, counts = [], [], {"quarter_sphere": 0, "close_up": 0}
    for s in range(args.seed, args.seed + args.plants):
        plant = generate_plant(s)
        rng = np.random.default_rng(np.random.SeedSequence([s, 0x5C4]))
        with SimWorld(plant, scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            poses = [(vp.name, vp.T_base_cam, None) for vp in quarter_sphere_viewpoints(plant.centroid_base_m, radius=cfg.view_radius_m)]
            ripe_like = [f for f in plant.fruits if f.cls in ("ripe", "half_ripe")]
            others = [f for f in plant.fruits if f.cls not in ("ripe", "half_ripe")]
            rng.shuffle(others)
            axis = np.asarray(plant.centroid_base_m, float)[:2]
            for f in ripe_like + others[:args.close_ups]:
                tilt = float(rng.choice(TILTS_DEG))
                r = float(np.max(f.radii_m))
                poses.append((f"close{f.id:03d}", close_up_pose(np.asarray(f.center_base_m, float), axis, r,
                                                                robot.grasp_config.standoff_m, tilt), f.id))
            for name, T, target in poses:
                robot.move_camera(T)
                frame = robot.capture()
                ids = robot.render_of(frame).instance_ids
                fname = f"rgb/s{s}_{name}.png"
                write_image(args.out / fname, frame.rgb)
                image_id = len(images) + 1
                h, w = ids.shape
                images.append({"id": image_id, "file_name": fname, "width": w, "height": h, "seed": s,
                               "kind": "quarter_sphere" if target is None else "close_up"})
                counts["quarter_sphere" if target is None else "close_up"] += 1
                for f in plant.fruits:
                    m = ids == f.id
                    a = int(m.sum())
                    if a < MIN_AREA_PX:
                        continue
                    ys, xs = np.nonzero(m)
                    anns.append({"id": len(anns) + 1, "image_id": image_id, "category_id": cat_id[f.cls],
                                 "segmentation": _coco_rle(m), "area": float(a),
                                 "bbox": [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)],
                                 "iscrowd": 0, "fruit_id": int(f.id), "coloured_share": round(float(f.coloured_share), 4)})
        print(f"  plant {s}: {len(poses)} views", flush=True)
    (args.out / "annotations.json").write_text(json.dumps({
        "info": {"description": "harvest-generator plants seen as the harvest loop looks (benchmarks/simcam_harvest_views.py)",
                 "seeds": [args.seed, args.seed + args.plants - 1], "views": counts},
        "images": images, "annotations": anns, "categories": categories}))
    by_cls = {c["name"]: sum(a["category_id"] == c["id"] for a in anns) for c in categories}
    print(json.dumps({"out": str(args.out), "images": len(images), "views": counts, "labelled": by_cls}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
