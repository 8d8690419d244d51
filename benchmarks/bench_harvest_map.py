"""The semantic map of the first look against the truth: precision, recall, and how far a map fruit
lies from the observations it was fused from (the issue's "never more than 5 cm").

    .venv/bin/python benchmarks/bench_harvest_map.py [--seed 200] [--plants 20] [--depth ideal stereo]
        [--looks-only] [--label now] [--no-write]

Step 1 renders and perceives each plant's four quarter-sphere views once (the shipped pipeline, as
`p2ag eval harvest` does) and caches the observations in out/bench/looks_{depth}_{seed}_{plants}.pkl
(reused when present). Step 2 fuses them with the map of the source tree on PYTHONPATH and scores it
the way `p2ag eval harvest` scores its first look (`map.precision`, `map.recall`: a map fruit is found
when its centre lies within the true radius + 1 cm). Running step 2 with another checkout's src on
PYTHONPATH (`--label before --no-write`) scores that checkout's map on the same observations.

Seeds 200..219 are tuning plants (the map's rules were chosen on them); nothing here is held out.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

import numpy as np  # noqa: E402


def cache_looks(depth: str, seed: int, plants: int) -> Path:
    path = OUT / f"looks_{depth}_{seed}_{plants}.pkl"
    if path.exists():
        return path
    from p2ag.decision.grasp import GraspPlanner
    from p2ag.harvest.observe import observe_views
    from p2ag.sim.oracle import ground_truth
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld

    pipe = sim_pipeline()
    cfg = HarvestConfig(depth_mode=depth)
    out = []
    for s in range(seed, seed + plants):
        with SimWorld(generate_plant(s), scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
            look = observe_views(robot, pipe, vps)
            views = []
            for c in look.captures:
                for o in c.observations:
                    o.mask = None
                    o.not_mapped = None
                views.append((c.name, c.frame.T_base_cam, c.frame.camera, c.observations))
            planner = GraspPlanner(robot.grasp_config)
            gt = [(g.center, g.radius) for g in ground_truth(robot, planner, {v.name: v.eye_base_m for v in vps}, check_ik=False)]
            out.append({"seed": s, "views": views, "gt": gt})
        print(f"  looked at plant {s}", flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(out))
    return path


def score(path: Path) -> dict:
    from p2ag.mapping import semantic_map as sm

    n_map = n_gt = n_m = 0
    worst = 0.0
    recs = pickle.loads(path.read_bytes())
    for rec in recs:
        cfg = sm.MapConfig()
        try:  # the plant's region, where the map of this checkout has one (as observe_views sets it)
            from p2ag.mapping.viewpoints import axes_meeting_point

            c = axes_meeting_point([T for _, T, _, _ in rec["views"]])
            cfg = sm.MapConfig(roi_center_m=tuple(float(x) for x in c))
        except (ImportError, TypeError):
            pass
        m = sm.SemanticMap(cfg)
        for name, T, cam, obs in rec["views"]:
            for o in obs:
                o.not_mapped = None
            m.add(name, obs, T_base_cam=T, camera=cam)
        fruits = m.fruits()
        gt_c = np.array([g[0] for g in rec["gt"]])
        gt_r = np.array([g[1] for g in rec["gt"]])
        # the oracle's matching (p2ag.sim.oracle.match_to_gt): one-to-one, within the true radius + 1 cm
        from p2ag.sim.oracle import match_to_gt

        match = match_to_gt([f.center_base_m for f in fruits], list(gt_c), list(gt_r))
        n_map += len(fruits)
        n_gt += len(gt_c)
        n_m += len(match.pairs)
        for f in fruits:
            d = []
            for o in f.observations:
                P = o.points_base_m if o.points_base_m is not None and len(o.points_base_m) else np.asarray(o.xyz_base_m)[None]
                d.append(float(np.min(np.linalg.norm(np.asarray(P) - f.center_base_m, axis=1))))
            worst = max(worst, min(d))
    return {"plants": len(recs), "n_map": n_map, "n_gt": n_gt, "n_matched": n_m, "precision": n_m / max(n_map, 1),
            "recall": n_m / max(n_gt, 1), "max_dist_to_observations_m": worst}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--depth", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--looks-only", action="store_true", help="only render and cache the looks")
    ap.add_argument("--label", default="now", help="the row's label (e.g. 'before' with an older checkout on PYTHONPATH)")
    ap.add_argument("--no-write", action="store_true", help="print and save the JSON, leave docs/RESULTS.md alone")
    args = ap.parse_args()
    rows = {}
    for depth in args.depth:
        path = cache_looks(depth, args.seed, args.plants)
        if args.looks_only:
            continue
        rows[depth] = score(path)
        print(args.label, depth, json.dumps(rows[depth]), flush=True)
        (OUT / f"map_{args.label}_{depth}_{args.seed}.json").write_text(json.dumps(rows[depth], indent=1))
    if args.looks_only or args.no_write:
        return 0
    from results_md import machine_line, update_section

    lines = [machine_line(), "",
             f"`benchmarks/bench_harvest_map.py`: the first look of tuning plants {args.seed}..{args.seed + args.plants - 1} "
             "(the shipped pipeline: YOLACT + the classifier calibrated for the simulated camera), fused by the map and "
             "scored as `p2ag eval harvest` scores it (`map.precision`, `map.recall`). *before* rows: the same cached "
             "observations fused by the map of an earlier checkout (`--label before`, that checkout's src on PYTHONPATH). "
             "*max distance*: over every map fruit, from its centre to the nearest 3D point of the observations it was "
             "fused from (the nearest observation).", "",
             "| map | depth | plants | map fruit | true fruit | precision | recall | max distance to its observations (cm) |",
             "|---|---|---|---|---|---|---|---|"]
    for label in ("before", args.label):
        for depth in args.depth:
            f = OUT / f"map_{label}_{depth}_{args.seed}.json"
            if not f.exists():
                continue
            r = json.loads(f.read_text())
            lines.append(f"| {label} | {depth} | {r['plants']} | {r['n_map']} | {r['n_gt']} | {r['precision']:.3f} | "
                         f"{r['recall']:.3f} | {100 * r['max_dist_to_observations_m']:.3g} |")
    update_section("Map: precision, recall and distance to the observations", "\n".join(lines))
    print("updated docs/RESULTS.md: Map: precision, recall and distance to the observations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
