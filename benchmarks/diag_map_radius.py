"""How well the map measures a fruit's radius, with stereo and with ideal depth: the map's fused radius
against the true one on the quarter-sphere views of TUNING plants, for each rule of a view's radius before
its sphere fit (``MapConfig.radius_prior``: ``width``, half the mask's width, as shipped; ``fallback``, the outline radius
(:func:`p2ag.mapping.semantic_map.outline_radius`) only where a view's fit is ill-posed or rejected; ``outline``,
the outline radius as the fit's prior too; the last two are controls, not shipped).

    .venv/bin/python benchmarks/diag_map_radius.py [--seed 200] [--plants 30] [--masks segmenter|renderer]
        [--no-results]

Both depth modes see the same masks in the same views: the stereo camera's render also carries the ideal
depth, so each view is measured twice. ``--masks renderer``: the renderer's instance masks (geometry only);
``segmenter`` (default): the shipped pipeline's masks (``p2ag.sim.config.sim_pipeline``), each matched to the
true fruit that covers at least half of it (oracle). Then every map fruit is matched to the true fruit most
of its observations cover. Reported: the fused radius's error (median, 10 / 90 % quantiles), the same for
fruit under 14.5 mm (near the gripper's smallest radius, 12.5 mm: ``GRASP_RADIUS_RANGE_M``), and the two
ways the gate's radius check goes wrong: true radius at least 12.5 mm but mapped under it (the pick gate
drops the fruit as ``not_graspable``), and the other way (a fruit the gripper cannot hold, passed).
Refuses held-out plants (benchmarks/seeds.py).
Writes out/bench/map_radius_{masks}_{seed}_{plants}p.json and the section
"Map: a fruit's radius with stereo depth" of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

from results_md import machine_line, update_section  # noqa: E402
from seeds import held_out  # noqa: E402

from p2ag.decision.pick import GRASP_RADIUS_RANGE_M  # noqa: E402
from p2ag.geometry.measure import measure  # noqa: E402
from p2ag.mapping.semantic_map import MapConfig, SemanticMap  # noqa: E402
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints  # noqa: E402
from p2ag.sim.config import HarvestConfig, sim_pipeline  # noqa: E402
from p2ag.sim.oracle import gt_radius  # noqa: E402
from p2ag.sim.perception import gt_instances  # noqa: E402
from p2ag.sim.plant import generate_plant  # noqa: E402
from p2ag.sim.robot import SimRobot  # noqa: E402
from p2ag.sim.scene import SimWorld  # noqa: E402

PRIORS = ("width", "fallback", "outline")
DEPTHS = ("ideal", "stereo")
SMALL_M = 0.0145


def owner_of(ids: np.ndarray, mask: np.ndarray) -> int | None:
    vals = ids[mask]
    if not vals.size:
        return None
    cnt = np.bincount(vals.astype(np.int64))
    best = int(np.argmax(cnt))
    return best if best != 0 and cnt[best] >= 0.5 * vals.size else None


def plant_rows(seed: int, masks: str, pipe) -> dict[str, list[tuple[float, float]]]:
    """(true radius, mapped radius) of every map fruit on plant ``seed``, per ``depth/prior``."""
    cfg = HarvestConfig(depth_mode="stereo")
    world = SimWorld(generate_plant(seed), scene_seed=seed)
    try:
        robot = SimRobot(world, cfg, seed=seed)
        radii = {f.id: gt_radius(f.radii_m) for f in world.plant.fruits}
        maps = {(d, p): SemanticMap(MapConfig(radius_prior=p)) for d in DEPTHS for p in PRIORS}
        owner: dict[tuple[str, int], int | None] = {}
        for vp in quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m):
            robot.move_camera(vp.T_base_cam)
            frame = robot.capture()
            rr = robot.render_of(frame)
            if masks == "renderer":
                inst, _ = gt_instances(rr.instance_ids, cfg.min_gt_area_px)
            else:
                inst = pipe.process(frame, view=vp.name).instances
            for i in range(len(inst)):
                owner[(vp.name, i)] = owner_of(rr.instance_ids, inst.masks[i])
            for d, dm in (("stereo", rr.depth_m), ("ideal", rr.depth_ideal_m)):
                for p in PRIORS:  # each map its own observations: mapping writes into them (not_mapped)
                    obs = measure(inst, dm, rr.camera, T_base_cam=rr.T_base_cam, view=vp.name)
                    maps[(d, p)].add(vp.name, obs, rr.T_base_cam, rr.camera)
        out: dict[str, list[tuple[float, float]]] = collections.defaultdict(list)
        for (d, p), m in maps.items():
            for f in m.fruits():
                ids = [owner[(o.view, o.id)] for o in f.observations]
                ids = [i for i in ids if i is not None]
                if ids:
                    out[f"{d}/{p}"].append((radii[max(set(ids), key=ids.count)], float(f.radius_m)))
        return out
    finally:
        world.close()


def summary(rows: list[tuple[float, float]]) -> dict:
    A = np.asarray(rows, float).reshape(-1, 2)
    e = (A[:, 1] - A[:, 0]) * 1000
    small = A[:, 0] < SMALL_M
    lo = GRASP_RADIUS_RANGE_M[0]
    q = lambda v, x: round(float(np.quantile(v, x)), 2) if len(v) else None  # noqa: E731
    return {"n": int(len(A)), "median_mm": q(e, 0.5), "q10_mm": q(e, 0.1), "q90_mm": q(e, 0.9),
            "small_n": int(small.sum()), "small_median_mm": q(e[small], 0.5), "small_q10_mm": q(e[small], 0.1),
            "holdable_mapped_under": int(((A[:, 1] < lo) & (A[:, 0] >= lo)).sum()),
            "too_small_mapped_holdable": int(((A[:, 1] >= lo) & (A[:, 0] < lo)).sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=200, help="first tuning plant")
    ap.add_argument("--plants", type=int, default=30)
    ap.add_argument("--masks", choices=("segmenter", "renderer"), default="segmenter")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    a = ap.parse_args()
    seeds = range(a.seed, a.seed + a.plants)
    if held_out(a.seed, a.plants):
        sys.exit("diag_map_radius: error: held-out plants are not for diagnosis")
    pipe = sim_pipeline() if a.masks == "segmenter" else None
    rows: dict[str, list] = collections.defaultdict(list)
    t0 = time.time()
    for k, s in enumerate(seeds):
        for key, r in plant_rows(s, a.masks, pipe).items():
            rows[key].extend(r)
        print(f"plant {s} ({k + 1}/{a.plants}, {time.time() - t0:.0f} s)", flush=True)
    rep = {"seed": a.seed, "plants": a.plants, "masks": a.masks, "rows": {k: summary(v) for k, v in sorted(rows.items())}}
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"map_radius_{a.masks}_{a.seed}_{a.plants}p.json"
    path.write_text(json.dumps(rep, indent=1))
    print(json.dumps(rep["rows"], indent=1))
    if a.no_results:
        return
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             f"`benchmarks/diag_map_radius.py --seed {a.seed} --plants {a.plants} --masks {a.masks}`: tuning plants "
             f"{a.seed}..{a.seed + a.plants - 1}, the four quarter-sphere views, each measured with the stereo camera's depth and with "
             "the ideal depth of the same render, on the same masks (" +
             ("the shipped segmenter's" if a.masks == "segmenter" else "the renderer's") +
             "); every map fruit matched to the true fruit most of its observations cover. Radius errors in mm (map - truth); "
             "*small*: true radius under 14.5 mm; the last two columns count fruit on the wrong side of the gripper's smallest "
             f"radius ({GRASP_RADIUS_RANGE_M[0] * 1000:.1f} mm, the pick gate's check). Report: {path.relative_to(HERE.parent)}.", "",
             "| depth | a view's radius before its fit | map fruit | error median | q10 | q90 | small: n | small: median | small: q10 "
             "| holdable, mapped under 12.5 mm | too small, mapped holdable |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in DEPTHS:
        for p in PRIORS:
            r = rep["rows"].get(f"{d}/{p}")
            if r is None:
                continue
            name = {"width": "half the width (shipped)", "fallback": "outline where the fit fails (not shipped)",
                    "outline": "outline (not shipped)"}[p]
            lines.append(f"| {d} | {name} | {r['n']} | {r['median_mm']} | {r['q10_mm']} | {r['q90_mm']} | {r['small_n']} | "
                         f"{r['small_median_mm']} | {r['small_q10_mm']} | {r['holdable_mapped_under']} | {r['too_small_mapped_holdable']} |")
    lines += ["", "Reading: with half the width as each view's radius, a partly hidden fruit's chord pulls its map radius down "
              "(the q10 column), and more so with stereo depth, whose holes and smoothing reject or flatten more of the per-view "
              "sphere fits, which then fall back to that radius. The outline rule (`MapConfig.radius_prior = \"outline\"`) "
              "centres the errors and shortens the low tail but passes more fruit too small for the gripper (last column); it is "
              "a control, not shipped (the comment at `MapConfig.radius_prior` says why; section \"Harvest: the map's radius "
              "rule (tuning plants)\"). `fallback` (the outline only where a view's fit fails) lies between the two."]
    update_section(f"Map: a fruit's radius with stereo depth ({a.masks} masks)", "\n".join(lines))


if __name__ == "__main__":
    main()
