"""Diagnosis (oracle, tuning plants only): one first look per source on crowded plants, view by
view: where the planner puts its views, whether the arm got there, which ripe reachable fruit each
view shows (renderer masks, >= 40 px) and which the segmentation found, and the planner's gains.

    .venv/bin/python benchmarks/diag_nbv_looks.py --seeds 2203 2204 [--foliage dense] [--sources quarter-sphere sphere8 nbv]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[2203, 2204])
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--sources", nargs="+", default=["quarter-sphere", "sphere8", "nbv"])
    ap.add_argument("--perception", default="pipeline")
    args = ap.parse_args()
    from nbv_diag_plant import diag_plant
    from p2ag.harvest.viewpoints import make_viewpoint_source, observe_source
    from p2ag.sim.oracle import VISIBLE_MIN_PX
    from p2ag.sim.perception import make_perception

    pipe = None
    tot = {}
    for s in args.seeds:
        with diag_plant(s, args.foliage) as plant:
            robot, cfg, c, rr = plant.robot, plant.cfg, plant.centroid, plant.ripe_reachable
            print(f"plant {s}: ripe reachable {sorted(rr)}", flush=True)
            if not rr:
                continue
            perc = make_perception(args.perception, robot, pipe)
            pipe = perc if args.perception == "pipeline" else None
            for src in args.sources:
                source = make_viewpoint_source(src, c, robot, radius=cfg.view_radius_m, max_views=8, seed=s)
                t0 = time.perf_counter()
                look = observe_source(robot, perc, source, seed=s)
                seen_all, det_all = set(), set()
                for cap in look.captures:
                    ids = robot.render_of(cap.frame).instance_ids
                    u, n = np.unique(ids, return_counts=True)
                    seen = {int(i) for i, k in zip(u, n) if k >= VISIBLE_MIN_PX and int(i) in rr}
                    det = set()
                    for m in cap.instances.masks:
                        vals = ids[m]
                        if vals.size:
                            cnt = np.bincount(vals.astype(np.int64))
                            b = int(np.argmax(cnt))
                            if b in rr and cnt[b] >= 0.5 * vals.size:
                                det.add(b)
                    seen_all |= seen
                    det_all |= det
                    eye = cap.frame.T_base_cam[:3, 3] - c
                    print(f"   {src:14s} {cap.name:22s} reached={cap.reached} eye-c={np.round(eye, 2)} masks={len(cap.instances.masks)} "
                          f"obs={len(cap.observations)} seen={sorted(seen)} det={sorted(det)}")
                st = getattr(source, "stats", [])
                for x in st:
                    print("      stat", {k: (round(v, 5) if isinstance(v, float) else v) for k, v in x.items()})
                mf = look.semantic_map.fruits()
                print(f"   {src}: seen {len(seen_all)}/{len(rr)} detected {len(det_all)}/{len(rr)} map fruits {len(mf)} "
                      f"planning cpu {look.planning_cpu_s:.2f}s {time.perf_counter() - t0:.0f}s", flush=True)
                a = tot.setdefault(src, [0, 0, 0])
                a[0] += len(seen_all); a[1] += len(det_all); a[2] += len(rr)
    print(json.dumps(tot))
    return 0


if __name__ == "__main__":
    sys.exit(main())
