"""Approaches into crowded trusses: the grasp planner's candidate approaches, side by side in the
whole harvest loop (`p2ag eval harvest`), then the section "Harvest: approaches from the side of the
truss" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_approaches.py [--sets tuning dense-tuning] [--variants before shipped steep-above]
        [--jobs 2] [--force] [--no-results]

Variants (the planner's turns of the radial approach and its tilts, `GraspConfig.extra_azimuths_deg` /
`extra_elevations_deg`, set through `HarvestConfig.approach_azimuths_deg` / `approach_elevations_deg`):

- `before`: turns of +-20 and +-40 degrees (the planner until 2026-12-24);
- `shipped`: the planner's own (turns up to +-80 degrees);
- `steep-above`: the shipped turns plus tilts of 45 and 60 degrees from above.

Sets: `tuning` (plants 200..299, ideal and stereo depth), `dense-tuning` (dense plants 2200..2249, the
quarter sphere then NBV views, budget 8, ideal depth), `held-out` (plants 3000..3049, ideal and stereo)
and `dense-held-out` (dense plants 3500..3529, NBV 8). The held-out seeds lie outside every range used to
train or tune anything (training 1000..1119, segmenter views 5000..9300, tuning 200..299 and 2200..2249,
the older held-out sets 4000..4019 and 6000..6019).

Also, before the loop, `--blocked` asks the truth how many ripe reachable fruit of the tuning plants
have no clear approach among the candidates at the start, and how many of those have one when
the directions are sampled densely (turns every 10 degrees up to 90, tilts every 15 degrees from 75
below to 60 above) and the arm reaches it.

Each run's report is kept in out/bench/approaches_VARIANT_SET_DEPTH.json and reused unless --force.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from harvest_table import publish, table  # noqa: E402
from results_md import machine_line  # noqa: E402

SECTION = "Harvest: approaches from the side of the truss"
VARIANTS = {
    "before": {"approach_azimuths_deg": (-40.0, -20.0, 20.0, 40.0)},
    "shipped": {},
    "steep-above": {"approach_elevations_deg": (-60.0, -45.0, -30.0, -15.0, 15.0, 30.0, 45.0, 60.0)},
}
# name: (first seed, plants, foliage, depth modes, viewpoints, max views, which)
SETS = {
    "tuning": (200, 100, "normal", ("ideal", "stereo"), "quarter-sphere", None, "tuning"),
    "dense-tuning": (2200, 50, "dense", ("ideal",), "nbv", 8, "tuning, dense"),
    "held-out": (3000, 50, "normal", ("ideal", "stereo"), "quarter-sphere", None, "held-out"),
    "dense-held-out": (3500, 30, "dense", ("ideal",), "nbv", 8, "held-out, dense"),
}


def run_one(job: tuple[str, str, str, Path]) -> tuple[Path, float]:
    variant, set_name, depth, path = job
    from p2ag.evaluation.harvest import evaluate_harvest

    seed, plants, foliage, _, viewpoints, max_views, _ = SETS[set_name]
    t = time.perf_counter()
    rep = evaluate_harvest(plants, seed, depth_mode=depth, baseline=False, foliage=foliage, viewpoints=viewpoints,
                           max_views=max_views, config_overrides=VARIANTS[variant] or None)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rep))
    os.replace(tmp, path)
    return path, time.perf_counter() - t


def blocked_at_start(seed: int, plants: int) -> dict:
    """The truth's count of ripe reachable fruit with no clear approach at the start, and of those with
    a clear, reachable one among densely sampled directions."""
    import numpy as np

    from p2ag.decision.grasp import UP, GraspPlanner, tool_pose
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.config import HarvestConfig
    from p2ag.sim.oracle import ground_truth
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld
    from p2ag.types import Fruit

    out = {"ripe_reachable": 0, "blocked": {}, "clear_direction": {}, "clear_and_reached": {}, "turns": {}}
    for variant in ("before", "shipped"):
        cfg = HarvestConfig(**VARIANTS[variant])
        n_rr = n_blocked = n_any = n_reach = 0
        turns: list[list[float]] = []
        for s in range(seed, seed + plants):
            world = SimWorld(generate_plant(s), scene_seed=s)
            try:
                robot = SimRobot(world, cfg, seed=s)
                planner = GraspPlanner(robot.grasp_config)
                vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
                gt = ground_truth(robot, planner, {v.name: v.eye_base_m for v in vps})
                fr = [Fruit(id=g.id, center_base_m=g.center, radius_m=g.radius, label=g.cls, label_probs={}) for g in gt]
                for g in gt:
                    if not g.ripe_reachable:
                        continue
                    n_rr += 1
                    if g.clearance_m >= 0:
                        continue
                    n_blocked += 1
                    obst = [(o.center_base_m, o.radius_m) for o in fr if o.id != g.id]
                    radial = g.center - np.asarray(planner.config.shoulder_base_m)
                    radial[2] = 0.0
                    radial /= np.linalg.norm(radial)
                    any_clear, best = False, None
                    for az in range(-90, 91, 10):
                        a = math.radians(az)
                        h = np.array([math.cos(a) * radial[0] - math.sin(a) * radial[1],
                                      math.sin(a) * radial[0] + math.cos(a) * radial[1], 0.0])
                        for el in range(-75, 61, 15):
                            e = math.radians(el)
                            d = math.cos(e) * h - math.sin(e) * UP
                            gap = float(np.min(planner.gaps(g.center, d, g.radius, obst)))
                            if gap < 0:
                                continue
                            any_clear = True
                            T_g = tool_pose(g.center, d, keep_tilt=True)
                            T_p = tool_pose(g.center - d * (planner.config.standoff_m + g.radius), d, keep_tilt=True)
                            if (best is None or gap > best[0]) and planner.reachable(T_g) and planner.reachable(T_p) \
                                    and robot.can_reach([T_p, T_g]):
                                best = (gap, az, el)
                    n_any += any_clear
                    if best is not None:
                        n_reach += 1
                        turns.append([s, g.id, best[1], best[2]])
            finally:
                world.close()
        out["ripe_reachable"] = n_rr
        out["blocked"][variant] = n_blocked
        out["clear_direction"][variant] = n_any
        out["clear_and_reached"][variant] = n_reach
        out["turns"][variant] = turns
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", nargs="+", default=["tuning", "dense-tuning"], choices=sorted(SETS))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2, help="runs side by side (processes)")
    ap.add_argument("--force", action="store_true", help="run again even where a report is kept")
    ap.add_argument("--blocked", action="store_true", help="also count the fruit blocked at the start (truth, tuning plants)")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    jobs, cells = [], []
    for set_name in args.sets:
        for depth in SETS[set_name][3]:
            for variant in args.variants:
                path = OUT / f"approaches_{variant}_{set_name}_{depth}.json"
                cells.append((variant, set_name, depth, path))
                if args.force or not path.exists():
                    jobs.append((variant, set_name, depth, path))
    print(f"{len(jobs)} runs ({len(cells) - len(jobs)} kept)", flush=True)
    if jobs:
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for path, wall in pool.map(run_one, jobs):
                print(f"  {path.name}: {wall:.0f} s", flush=True)
    blocked_path = OUT / "approaches_blocked_tuning.json"
    if args.blocked and (args.force or not blocked_path.exists()):
        seed, plants = SETS["tuning"][0], SETS["tuning"][1]
        blocked_path.write_text(json.dumps(blocked_at_start(seed, plants)))
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written"
             f" ({max(1, args.jobs)} runs side by side: wall times are not comparable to single runs).", "",
             "`benchmarks/bench_approaches.py`: `p2ag eval harvest --no-baseline` (the shipped pipeline, pick model, "
             "gate, confirming look and targeted looks) with the grasp planner's candidate approaches as the only "
             "change between rows. *before*: the radial approach turned by +-20 and +-40 degrees (the planner until "
             "2026-12-24); *shipped*: turned by up to +-80 degrees (`GraspConfig.extra_azimuths_deg`); *steep-above*: "
             "the shipped turns plus tilts of 45 and 60 degrees from above (not shipped). Every turn gets the same "
             "tilts (from below 15 to 60 degrees, from above 15 and 30). Which plants: tuning 200..299 and dense "
             "2200..2249 (the variants were chosen on them). The held-out check is the section \"Harvest: fresh held-out "
             "plants 3000..3049 and dense 3500..3529, the session's start against its end (issues 19 and 22)\" (`--sets "
             "held-out dense-held-out` runs the variants there).", "",
             *table([(variant, SETS[set_name][6], json.loads(path.read_text())) for variant, set_name, _, path in cells])]
    if blocked_path.exists():
        b = json.loads(blocked_path.read_text())
        lines += ["", f"The truth at the start of the tuning plants 200..299 (`--blocked`; `p2ag.sim.oracle.ground_truth`, "
                  f"the true fruit as obstacles): of {b['ripe_reachable']} ripe reachable fruit, "
                  + "; ".join(f"with the *{v}* candidates {b['blocked'][v]} have no clear approach, of which "
                              f"{b['clear_direction'][v]} have a clear one among the densely sampled directions and "
                              f"{b['clear_and_reached'][v]} a clear one the arm reaches" for v in ("before", "shipped"))
                  + ". Densely sampled: turns of the radial approach every 10 degrees up to 90, tilts every 15 degrees "
                  "from 75 below to 60 above. (turn, tilt) of the clearest reached direction, *before*'s blocked fruit "
                  "(+ tilt = from above): " + ", ".join(f"({t[2]}, {t[3]})" for t in b["turns"]["before"]) + "."]
    publish(lines, args.note, SECTION, write=not args.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
