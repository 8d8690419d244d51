"""The timing of the perception cycle per stage on saved simulated frames (``p2ag bench``)."""

from __future__ import annotations

import os
import platform
import time
from datetime import datetime, timezone
from typing import Any

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import decide, default_pick_model
from p2ag.harvest.confirm import ConfirmingLook
from p2ag.harvest.observe import observe_views
from p2ag.harvest.replay import ReplayRobot
from p2ag.harvest.viewpoints import make_viewpoint_source, observe_source
from p2ag.sim.plant import generate_plant
from p2ag.sim.config import HarvestConfig, sim_pipeline
from p2ag.sim.robot import SimRobot
from p2ag.sim.scene import SimWorld


def time_cycles(plants: int, repeats: int, seed: int, depth_mode: str, threads: int = 2,
                foliage: str = "normal", viewpoints: str = "quarter-sphere", max_views: int | None = None) -> dict[str, Any]:
    """``p2ag bench``'s report: render each plant's views once, then time the per-view stages, the
    fusion and the decision on those saved frames (replayed through :func:`observe_views`; no
    rendering or physics in the numbers).

    With a planning source (``viewpoints`` random8 or nbv) the views are those it chose in one live
    look per plant, and the planning's CPU time in that look (choices and the arm's reach checks,
    no rendering) is reported per planned view beside the replayed cycle."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    cfg = HarvestConfig(depth_mode=depth_mode)
    pipe = sim_pipeline(threads)
    model = default_pick_model()
    confirmer = ConfirmingLook(pipe, min_p_ripe=model.gate.min_view_p_ripe)
    saved = []
    planning_cpu: list[float] = []  # per planned view
    planning_per_look: list[float] = []
    n_views: list[int] = []
    for k in range(plants):
        s = seed + k
        with SimWorld(generate_plant(s, foliage=foliage), scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            source = make_viewpoint_source(viewpoints, world.plant.centroid_base_m, robot, radius=cfg.view_radius_m,
                                           max_views=max_views, seed=s)
            live = observe_source(robot, pipe, source, seed=s)
            frames = []
            for c in live.captures:
                c.frame.name = c.name
                frames.append(c.frame)
            n_views.append(len(frames))
            planning_per_look.append(live.planning_cpu_s)
            if live.planned_views:
                planning_cpu.append(live.planning_cpu_s / live.planned_views)
            # the close-up of the confirming look at the live look's first decision, rendered once too
            vpos = {v.name: v.eye_base_m for v in source.viewpoints}  # the poses the decision approaches from
            first = decide(live.semantic_map.fruits(), model, GraspPlanner(robot.grasp_config), vpos)
            if first.plan.pick:
                robot.move_camera(confirmer.camera_pose(first.plan))
                fr = robot.capture()
                fr.name = "confirm"
                frames.append(fr)
            replay = ReplayRobot(frames, robot.grasp_config, source=f"plant {s}")
            saved.append((replay, vpos, n_views[-1]))
    planner = GraspPlanner(saved[0][0].grasp_config)
    stages: dict[str, list[float]] = {k: [] for k in ("segmentation", "classification", "measurement", "fusion", "decision",
                                                      "confirming_look")}
    cycles: list[float] = []
    cycles_confirm: list[float] = []
    n_obs = []
    with Progress(TextColumn("timing cycles"), BarColumn(), MofNCompleteColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants * repeats)
        for replay, vpos, n in saved:
            views = replay.viewpoints()[:n]
            close_up = len(replay.frames) > n
            for r in range(repeats + 1):  # the first round warms up and is not counted
                t0 = time.perf_counter()
                look = observe_views(replay, pipe, views)
                t1 = time.perf_counter()
                dec = decide(look.semantic_map.fruits(), model, planner, vpos)
                t2 = time.perf_counter()
                if dec.plan.pick and close_up:  # the close-up: perception and the checks (no rendering)
                    confirmer.check(replay, dec.plan)
                t3 = time.perf_counter()
                if r == 0:
                    continue
                stages["confirming_look"].append(t3 - t2)
                for k in ("segmentation", "classification", "measurement"):
                    stages[k].append(sum(c.timings_s.get(k, 0.0) for c in look.captures))
                stages["fusion"].append(sum(c.timings_s.get("fusion_add", 0.0) + c.timings_s.get("fusion", 0.0) for c in look.captures))
                stages["decision"].append(t2 - t1)
                cycles.append(t2 - t0)
                cycles_confirm.append(t3 - t0)
                n_obs.append(len(look.semantic_map.observations))
                prog.advance(task)
    rep = {
        "what": "median milliseconds per cycle of views (the four of the quarter sphere, or those a planning source chose: segmentation, classification, measurement summed over the views; fusion = map association + sphere fits; decision = pick model + grasp planning; confirming_look = the close-up's perception and checks, from the first target's pre-grasp pose), on saved simulated frames",
        "segmenter": type(pipe.segmenter).__name__,
        "classifier": type(pipe.classifier).__name__ if pipe.classifier is not None else "none",
        "pick_model": model.name, "depth": depth_mode, "foliage": foliage,
        "image_size": list(cfg.image_size), "plants": plants, "repeats": repeats, "threads": threads,
        "stage_ms_median": {k: round(1000 * float(np.median(v)), 2) for k, v in stages.items()},
        "cycle_ms_median": round(1000 * float(np.median(cycles)), 2),
        "cycle_ms_p90": round(1000 * float(np.percentile(cycles, 90)), 2),
        "cycle_with_confirming_look_ms_median": round(1000 * float(np.median(cycles_confirm)), 2),
        "cycle_with_confirming_look_ms_p90": round(1000 * float(np.percentile(cycles_confirm, 90)), 2),
        "observations_per_cycle_median": float(np.median(n_obs)),
        "viewpoints": viewpoints, "max_views": max_views,
        "views_per_cycle_median": float(np.median(n_views)),
        # a planning source's choices in the live look of each plant (CPU time: reach checks included, rendering not)
        "planning_cpu_ms_per_planned_view_median": round(1000 * float(np.median(planning_cpu)), 2) if planning_cpu else None,
        "planning_cpu_ms_per_look_median": round(1000 * float(np.median(planning_per_look)), 2),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_implementation()} {platform.python_version()}",
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
    }
    return rep

