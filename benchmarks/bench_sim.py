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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/RESULTS.md alone")
    args = ap.parse_args()
    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    gen_t, build_t, ik_t, render_t, truth_t, mode_t = [], [], [], [], [], {"noisy": [], "stereo": []}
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
        f"shadows off. The machine was shared (1-minute load average {load:.1f} on 2 cores at the end of the run), so "
        "these are pessimistic.",
        "",
        "| step | time |",
        "|---|---|",
        *[f"| {a} | {b} |" for a, b in rows],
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
