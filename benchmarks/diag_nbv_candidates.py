"""Diagnosis (oracle, tuning plants only): what the planner's candidate poses could see on crowded
plants. For each plant: the ripe reachable fruit the four quarter-sphere views see (renderer masks,
>= 40 px), then for every candidate pose of a wider set (radii, azimuths, elevations): whether it
passes the arm's reach limits and IK, and which ripe reachable fruit unseen by the four it shows.
Prints the best greedy oracle choice of 4 extra views (an upper bound for any planner over that set).

    .venv/bin/python benchmarks/diag_nbv_candidates.py --seeds 2200 2201 2202 [--foliage dense]

Truth is read here on purpose: this is the diagnosis, not the planner.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[2200, 2201, 2202])
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--radii", type=float, nargs="+", default=[0.25, 0.35, 0.5])
    ap.add_argument("--azimuths", type=float, nargs="+", default=list(np.linspace(-70, 70, 7)))
    ap.add_argument("--elevations", type=float, nargs="+", default=[-45, -30, -15, 0, 20, 40, 55])
    args = ap.parse_args()
    from nbv_diag_plant import diag_plant
    from p2ag.harvest.viewpoints import camera_reach, candidate_viewpoints, within_reach_limits
    from p2ag.sim.oracle import VISIBLE_MIN_PX

    OUT.mkdir(parents=True, exist_ok=True)
    allrec = []
    for s in args.seeds:
        t0 = time.perf_counter()
        with diag_plant(s, args.foliage) as plant:
            robot, c, vps, gt, rr = plant.robot, plant.centroid, plant.quarter, plant.gt, plant.ripe_reachable
            zs = {g.id: float(g.center[2]) for g in gt}
            if not rr:
                print(json.dumps({"seed": s, "ripe_reachable": 0}), flush=True)
                continue

            def seen_from(T):
                ok = robot.move_camera(T)
                ids, cnt = np.unique(robot.render_of(robot.capture()).instance_ids, return_counts=True)
                return ok, {int(i) for i, n in zip(ids, cnt) if n >= VISIBLE_MIN_PX and int(i) in rr}

            base = set()
            for v in vps:
                base |= seen_from(v.T_base_cam)[1]
            reach = camera_reach(robot)
            cands = candidate_viewpoints(c, radii=args.radii, azimuths_deg=args.azimuths, elevations_deg=args.elevations)
            rows = []
            for v in cands:
                lim = within_reach_limits(robot, v.T_base_cam)
                ik = bool(reach(v.T_base_cam)) if lim else False
                ok, seen = seen_from(v.T_base_cam)
                rows.append({"name": v.name, "limits": lim, "ik": ik, "moved": ok, "new": sorted(seen - base), "all": sorted(seen)})
            # greedy oracle among the IK-reachable candidates
            got, picks = set(base), []
            for _ in range(4):
                best = max((r for r in rows if r["ik"]), key=lambda r: len(set(r["all"]) - got), default=None)
                if best is None or not set(best["all"]) - got:
                    break
                picks.append(best["name"])
                got |= set(best["all"])
            got_any = set(base).union(*[set(r["all"]) for r in rows])
            got_ik = set(base).union(*[set(r["all"]) for r in rows if r["ik"]])
            rec = {"seed": s, "ripe_reachable": len(rr), "quarter": len(base), "any_candidate": len(got_any),
                   "ik_candidates": len(got_ik), "greedy4": len(got), "greedy_picks": picks,
                   "n_cands": len(rows), "n_limits": sum(r["limits"] for r in rows), "n_ik": sum(r["ik"] for r in rows),
                   "centroid": [round(float(x), 3) for x in c],
                   "rr_z": sorted(round(zs[i], 3) for i in rr), "hidden_z": sorted(round(zs[i], 3) for i in rr - base),
                   "rows": rows}
            allrec.append(rec)
            print(json.dumps({k: v for k, v in rec.items() if k != "rows"}), f"{time.perf_counter() - t0:.0f} s", flush=True)
            good = [r for r in rows if r["new"]]
            for r in sorted(good, key=lambda r: -len(r["new"]))[:15]:
                print("   ", r["name"], "limits" if r["limits"] else "-", "ik" if r["ik"] else "-", r["new"])
    (OUT / f"diag_nbv_candidates_{args.foliage}.json").write_text(json.dumps(allrec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
