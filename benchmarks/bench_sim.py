"""Speed of the greenhouse simulator: building a plant, and producing views at 640x480.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_sim.py [--plants 4]

For each plant: generate_plant, then SimWorld (MjSpec build + compile + MjData). For each of
its four quarter-sphere views: IK, render (RGB + depth + segmentation passes, shadows off) and
ground truth (analytic silhouettes). A "view" is IK + render + ground truth; the end-to-end
figure is `write_dataset` (PNG encoding, COCO RLE, JSON included) over the same plants. Also
times the noisy and stereo depth modes. Writes the "Simulator" section of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

import numpy as np  # noqa: E402

from p2ag.mapping.viewpoints import quarter_sphere_viewpoints  # noqa: E402
from p2ag.sim.dataset import plant_seeds, write_dataset  # noqa: E402
from p2ag.sim.plant import generate_plant  # noqa: E402
from p2ag.sim.scene import SimWorld  # noqa: E402
from p2ag.sim.truth import view_truth  # noqa: E402
from p2ag.types import CameraIntrinsics  # noqa: E402


def sim_colour_stats(seed: int, plants: int = 6) -> list[str]:
    """Per-class fruit colour of rendered views, measured as colour_stats measures Laboro: the
    circular-mean hue and the median saturation/value of each fruit's mask (eroded 2 px, at
    least 50 px), then the mean +- sd over fruit. Returns markdown table rows."""
    import cv2

    from p2ag.sim.plant import LABORO_HSV

    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_colour_"))
    try:
        write_dataset(tmp / "c", plants=plants, seed=seed + 1000, viewpoints="random", views_per_plant=3,
                      width=640, height=480, neighbours=True, progress=False)
        gt = __import__("json").loads((tmp / "c" / "ground_truth.json").read_text())
        cls_of = {f["id"]: f["class"] for f in gt["fruits"]}
        per: dict[str, list] = {}
        for name in gt["views"]:
            bgr = cv2.imread(str(tmp / "c" / "rgb" / f"{name}.png"))
            hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
            ids = cv2.imread(str(tmp / "c" / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
            for fid in np.unique(ids):
                if fid == 0:
                    continue
                m = cv2.erode((ids == fid).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
                if m.sum() < 50:
                    continue
                px = hsv[m].astype(np.float64)
                ang = px[:, 0] * (2 * np.pi / 180.0)
                h = (np.degrees(np.arctan2(np.sin(ang).mean(), np.cos(ang).mean())) / 2.0) % 180.0
                per.setdefault(cls_of[int(fid)], []).append((h - 180.0 if h > 120 else h, np.median(px[:, 1]), np.median(px[:, 2])))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rows = []
    for cls in ("ripe", "half_ripe", "unripe", "rotten"):
        if cls not in per:
            continue
        r = np.array(per[cls])
        ref = LABORO_HSV.get(cls)
        ref_s = (f"{ref['h'][0]:.1f} +- {ref['h'][1]:.1f} | {ref['s'][0]:.0f} +- {ref['s'][1]:.0f} | {ref['v'][0]:.0f} +- {ref['v'][1]:.0f}"
                 if ref else "- | - | -")
        rows.append(f"| {cls} | {len(r)} | {r[:, 0].mean():.1f} +- {r[:, 0].std():.1f} | {r[:, 1].mean():.0f} +- {r[:, 1].std():.0f} | "
                    f"{r[:, 2].mean():.0f} +- {r[:, 2].std():.0f} | {ref_s} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/RESULTS.md alone")
    args = ap.parse_args()
    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    load0 = os.getloadavg()[0]
    gen_t, build_t, ik_t, render_t, truth_t, mode_t = [], [], [], [], [], {"noisy": [], "stereo": []}
    view_cpu = []  # process CPU seconds (all threads, the renderer's included) per ideal view
    n_fruit, n_geoms = [], []
    for i in range(args.plants):
        ps, ss, _ = plant_seeds(args.seed, i)
        t = time.perf_counter()
        plant = generate_plant(ps)
        gen_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        world = SimWorld(plant, ss)
        build_t.append(time.perf_counter() - t)
        n_fruit.append(len(plant.fruits))
        n_geoms.append(world.model.ngeom)
        world.render(cam)  # warm-up: GL context and texture upload
        for vp in quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.4):
            c0 = time.process_time()
            t = time.perf_counter()
            res = world.move_camera_to(vp.T_base_cam)
            ik_t.append(time.perf_counter() - t)
            if not res.ok:
                continue
            t = time.perf_counter()
            rr = world.render(cam, "ideal")
            render_t.append(time.perf_counter() - t)
            t = time.perf_counter()
            view_truth(plant.fruits, rr.instance_ids, rr.T_base_cam, cam)
            truth_t.append(time.perf_counter() - t)
            view_cpu.append(time.process_time() - c0)
            for mode in mode_t:
                t = time.perf_counter()
                world.render(cam, mode, rng=np.random.default_rng(0))
                mode_t[mode].append(time.perf_counter() - t)
        world.close()
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    try:
        t = time.perf_counter()
        summary = write_dataset(tmp / "out", plants=args.plants, seed=args.seed, progress=False)
        e2e = time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    colour_rows = sim_colour_stats(args.seed)
    med = statistics.median
    view_s = med(ik_t) + med(render_t) + med(truth_t)
    load = os.getloadavg()[0]
    rows = [
        ("build a plant: generate_plant (numpy)", f"{med(gen_t) * 1000:.0f} ms"),
        ("build a plant: SimWorld (MjSpec build + compile)", f"{med(build_t) * 1000:.0f} ms ({int(med(n_geoms))} geoms, {med(n_fruit):.0f} fruit)"),
        ("IK to a quarter-sphere viewpoint", f"{med(ik_t) * 1000:.1f} ms"),
        ("render RGB + ideal depth + instance ids (640x480)", f"{med(render_t) * 1000:.1f} ms"),
        ("ground truth of a view (all fruit of the plant)", f"{med(truth_t) * 1000:.1f} ms"),
        ("**views per second, ideal depth (IK + render + truth)**", f"**{1.0 / view_s:.1f}**"),
        ("CPU time per view (IK + render + truth, all threads of the process)",
         f"{med(view_cpu) * 1000:.0f} ms = {1.0 / med(view_cpu):.1f} views per CPU-second"),
        ("render with noisy depth", f"{med(mode_t['noisy']) * 1000:.1f} ms"),
        ("render with stereo depth (2nd camera + StereoSGBM)", f"{med(mode_t['stereo']) * 1000:.1f} ms"),
        (f"`write_dataset`, {args.plants} plants x 4 views, end to end (build, PNG, COCO, JSON)",
         f"{e2e:.1f} s = {summary.frames / e2e:.2f} frames/s"),
    ]
    body = "\n".join([
        machine_line(),
        "",
        f"`benchmarks/bench_sim.py --plants {args.plants}`: medians over {args.plants} plants x 4 quarter-sphere views, "
        f"640x480, MuJoCo {__import__('mujoco').__version__} with MUJOCO_GL={os.environ.get('MUJOCO_GL')} (Mesa on the CPU), "
        f"shadows off. The machine was shared (1-minute load average {load0:.1f} at the start and {load:.1f} at the end of the "
        "run, on 2 cores), so wall-clock figures are pessimistic and vary between runs by a factor of 2-3 "
        "(11.1 views/s was measured at load 5.8, 3.9 at load 8.4); the CPU time per view varies less.",
        "",
        "| step | time |",
        "|---|---|",
        *[f"| {a} | {b} |" for a, b in rows],
        "",
        "Fruit colour in rendered images against the Laboro photos the albedos were drawn from "
        "(OpenCV HSV: hue 0-180, saturation and value 0-255; per fruit the circular-mean hue and median S, V of its "
        "eroded mask, then mean +- sd over fruit; simulated: 6 plants x 3 random views with camera effects; "
        "Laboro: `python -m p2ag.sim.colour_stats`, which has no rotten class):",
        "",
        "| class | sim fruit | sim hue | sim sat | sim val | Laboro hue | Laboro sat | Laboro val |",
        "|---|---|---|---|---|---|---|---|",
        *colour_rows,
        "",
        "Each plant's stems and leaves are merged into a few meshes: the software renderer pays per geom "
        "(about 0.1 ms each), so one ellipsoid per leaflet (1,700 geoms with neighbours) cost 160 ms per RGB pass "
        "against 16 ms now.",
    ])
    print(body)
    if not args.no_write:
        update_section("Simulator", body)


if __name__ == "__main__":
    main()
