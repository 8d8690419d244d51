"""Tuning (tuning plants only, never 6000..): detection of the ripe reachable fruit in the first look
of an NBV variant, with the pipeline, on crowded plants; the oracle (renderer masks) only scores.

    .venv/bin/python benchmarks/diag_nbv_tune.py --seeds 2220 2244 2221 --variant NAME [--perception pipeline]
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
    ap.add_argument("--seeds", type=int, nargs="+", default=[2220, 2244, 2221])
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--source", default="nbv")
    ap.add_argument("--kw", default="{}", help="JSON keyword arguments for make_viewpoint_source's planner")
    ap.add_argument("--perception", default="pipeline")
    ap.add_argument("-v", action="store_true")
    args = ap.parse_args()
    from nbv_diag_plant import diag_plant
    from p2ag.harvest.viewpoints import make_viewpoint_source, observe_source
    from p2ag.sim.oracle import detected_ids
    from p2ag.sim.perception import make_perception

    kw = json.loads(args.kw)
    pipe = None
    det = tot = views = 0
    cpu = []
    for s in args.seeds:
        with diag_plant(s, args.foliage) as plant:
            robot, cfg, c, rr = plant.robot, plant.cfg, plant.centroid, plant.ripe_reachable
            if not rr:
                continue
            perc = make_perception(args.perception, robot, pipe)
            pipe = perc if args.perception == "pipeline" else None
            source = make_viewpoint_source(args.source, c, robot, radius=cfg.view_radius_m, max_views=8, seed=s, **kw)
            orig, proc = source.next_view, [0.0]

            def timed(caps, orig=orig, proc=proc):  # the process's CPU too (the segmenter's threads included)
                c0 = time.process_time()
                try:
                    return orig(caps)
                finally:
                    proc[0] += time.process_time() - c0

            source.next_view = timed
            look = observe_source(robot, perc, source, seed=s)
            found = detected_ids(robot, look) & rr
            det += len(found)
            tot += len(rr)
            views += len(look.captures)
            if look.planned_views:
                cpu.append(look.planning_cpu_s / look.planned_views)
            print(f"plant {s}: detected {len(found)}/{len(rr)} views {[c.name for c in look.captures]} "
                  f"cpu/view {1000 * look.planning_cpu_s / max(1, look.planned_views):.0f} ms (planning thread), "
                  f"{1000 * proc[0] / max(1, look.planned_views):.0f} ms (process)", flush=True)
            if args.v:
                for x in getattr(source, "stats", []):
                    print("      ", {k: (round(v, 5) if isinstance(v, float) else v) for k, v in x.items()})
    print(json.dumps({"source": args.source, "kw": kw, "detected": det, "ripe_reachable": tot, "views": views,
                      "cpu_ms_per_planned_view_median": round(1000 * float(np.median(cpu)), 1) if cpu else None}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
