"""Pictures of the simulator for docs/images/ (rerun to refresh them).

    MUJOCO_GL=egl .venv/bin/python benchmarks/sim_images.py [--seed 0]

- ``sim_quarter_sphere.png``: the four quarter-sphere views (left, centre, right, top) of one
  plant, side by side, with the instance masks outlined;
- ``sim_depth_modes.png``: one view's RGB and its depth in the three modes (ideal, noisy,
  stereo), colour-mapped over the same range (black = no reading);
- ``sim_foliage.png``: one plant (``--foliage-seed``, a tuning plant) at each ``--foliage`` level
  (rows sparse, normal, dense), seen from the four quarter-sphere views of the harvest (radius
  0.45 m), instance masks outlined.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from p2ag.io.atomic import write_image  # noqa: E402
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints  # noqa: E402
from p2ag.sim.dataset import plant_seeds  # noqa: E402
from p2ag.sim.plant import generate_plant  # noqa: E402
from p2ag.sim.scene import SimWorld  # noqa: E402
from p2ag.types import CameraIntrinsics  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "images"


def label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.rectangle(img, (0, 0), (8 + 11 * len(text), 26), (0, 0, 0), -1)
    cv2.putText(img, text, (5, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def outline(rgb: np.ndarray, ids: np.ndarray) -> np.ndarray:
    out = rgb.copy()
    for fid in np.unique(ids):
        if fid == 0:
            continue
        m = (ids == fid).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out, contours, -1, (255, 255, 255), 1)
    return out


def colour_depth(d: np.ndarray, lo: float, hi: float) -> np.ndarray:
    x = np.clip((d - lo) / (hi - lo), 0, 1)
    img = cv2.applyColorMap((255 * (1 - x)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
    img[~(d > 0)] = 0
    return img


def foliage_figure(seed: int) -> Path:
    """``sim_foliage.png`` (see the module doc)."""
    from p2ag.sim.plant import FOLIAGE_LEVELS

    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    rows = []
    for level in FOLIAGE_LEVELS:
        plant = generate_plant(seed, foliage=level)
        with SimWorld(plant, seed) as world:
            tiles = []
            for vp in quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.45):
                res = world.move_camera_to(vp.T_base_cam)
                rr = world.render(cam, "ideal")
                tiles.append(label(outline(rr.rgb, rr.instance_ids), f"{level}: {vp.name}" + ("" if res.ok else " (unreachable)")))
        rows.append(np.hstack([cv2.resize(t, (320, 240), interpolation=cv2.INTER_AREA) for t in tiles]))
    path = OUT / "sim_foliage.png"
    write_image(path, np.vstack(rows))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=6, help="dataset seed whose first plant is shown (6: a normal-size plant with ripe, half-ripe and unripe fruit)")
    ap.add_argument("--foliage-seed", type=int, default=2200, help="plant seed of sim_foliage.png (a foliage tuning plant)")
    ap.add_argument("--only-foliage", action="store_true", help="only sim_foliage.png")
    args = ap.parse_args()
    print(f"wrote {foliage_figure(args.foliage_seed)}")
    if args.only_foliage:
        return
    ps, ss, _ = plant_seeds(args.seed, 0)
    plant = generate_plant(ps)
    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    with SimWorld(plant, ss) as world:
        tiles, renders = [], {}
        for vp in quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.4):
            res = world.move_camera_to(vp.T_base_cam)
            rr = world.render(cam, "ideal")
            renders[vp.name] = rr
            tiles.append(label(outline(rr.rgb, rr.instance_ids), vp.name + ("" if res.ok else " (unreachable)")))
        half = [cv2.resize(t, (480, 360), interpolation=cv2.INTER_AREA) for t in tiles]
        write_image(OUT / "sim_quarter_sphere.png", np.hstack(half))
        assert world.move_camera_to(quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.4)[1].T_base_cam).ok
        modes = {m: world.render(cam, m, rng=np.random.default_rng(0)) for m in ("ideal", "noisy", "stereo")}
    d = modes["ideal"].depth_m
    lo, hi = float(np.percentile(d[d > 0], 1)), float(np.percentile(d[d > 0], 80))
    tiles = [label(modes["ideal"].rgb, "rgb (centre)")] + [label(colour_depth(modes[m].depth_m, lo, hi), f"depth: {m}") for m in modes]
    tiles = [cv2.resize(t, (480, 360), interpolation=cv2.INTER_AREA) for t in tiles]
    write_image(OUT / "sim_depth_modes.png", np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])]))
    print(f"wrote {OUT / 'sim_quarter_sphere.png'} and {OUT / 'sim_depth_modes.png'} (depth colour range {lo:.2f}-{hi:.2f} m)")


if __name__ == "__main__":
    main()
