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
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.sim.plant import generate_plant
from p2ag.sim.config import HarvestConfig, sim_pipeline
from p2ag.sim.robot import SimRobot
from p2ag.sim.scene import SimWorld


def time_cycles(plants: int, repeats: int, seed: int, depth_mode: str, threads: int = 2,
                foliage: str = "normal") -> dict[str, Any]:
    """``p2ag bench``'s report: render each plant's four views once, then time the per-view stages, the
    fusion and the decision on those saved frames (replayed through :func:`observe_views`; no
    rendering or physics in the numbers)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    cfg = HarvestConfig(depth_mode=depth_mode)
    pipe = sim_pipeline(threads)
    model = default_pick_model()
    confirmer = ConfirmingLook(pipe, min_p_ripe=model.gate.min_view_p_ripe)
    saved = []
    for k in range(plants):
        s = seed + k
        with SimWorld(generate_plant(s, foliage=foliage), scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
            frames = []
            for v in vps:
                robot.move_camera(v.T_base_cam)
                fr = robot.capture()
                fr.name = v.name
                frames.append(fr)
            # the close-up of the confirming look at the first decision's target, rendered once too
            vpos = {v.name: v.eye_base_m for v in vps}
            first = decide(observe_views(ReplayRobot(frames, robot.grasp_config), pipe, vps).semantic_map.fruits(), model,
                           GraspPlanner(robot.grasp_config), vpos)
            if first.plan.pick:
                robot.move_camera(confirmer.camera_pose(first.plan))
                fr = robot.capture()
                fr.name = "confirm"
                frames.append(fr)
            replay = ReplayRobot(frames, robot.grasp_config, source=f"plant {s}")
            saved.append((replay, vpos))
    planner = GraspPlanner(saved[0][0].grasp_config)
    stages: dict[str, list[float]] = {k: [] for k in ("segmentation", "classification", "measurement", "fusion", "decision",
                                                      "confirming_look")}
    cycles: list[float] = []
    cycles_confirm: list[float] = []
    n_obs = []
    with Progress(TextColumn("timing cycles"), BarColumn(), MofNCompleteColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants * repeats)
        for replay, vpos in saved:
            views = replay.viewpoints()[:4]
            for r in range(repeats + 1):  # the first round warms up and is not counted
                t0 = time.perf_counter()
                look = observe_views(replay, pipe, views)
                t1 = time.perf_counter()
                dec = decide(look.semantic_map.fruits(), model, planner, vpos)
                t2 = time.perf_counter()
                if dec.plan.pick and len(replay.frames) > 4:  # the close-up: perception and the checks (no rendering)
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
        "what": "median milliseconds per four-view cycle (4 frames: segmentation, classification, measurement summed over the views; fusion = map association + sphere fits; decision = pick model + grasp planning; confirming_look = the close-up's perception and checks, from the first target's pre-grasp pose), on saved simulated frames",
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
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_implementation()} {platform.python_version()}",
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
    }
    return rep

