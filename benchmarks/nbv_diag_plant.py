"""The simulated plant of the NBV diagnosis scripts (diag_nbv_*.py, tuning plants only): the world,
the robot, the fruit centroid, the four quarter-sphere views and the truth of which fruit are ripe
and reachable (oracle: for scoring, never for the planner)."""

from __future__ import annotations

import os
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator

os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass
class DiagPlant:
    world: Any
    robot: Any
    cfg: Any
    centroid: Any
    quarter: list
    gt: list
    ripe_reachable: set


@contextmanager
def diag_plant(seed: int, foliage: str) -> Iterator[DiagPlant]:
    from p2ag.decision.grasp import GraspPlanner
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.config import HarvestConfig
    from p2ag.sim.oracle import ground_truth
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld

    with SimWorld(generate_plant(seed, foliage=foliage), scene_seed=seed) as world:
        cfg = HarvestConfig()
        robot = SimRobot(world, cfg, seed=seed)
        c = world.plant.centroid_base_m
        vps = quarter_sphere_viewpoints(c, radius=cfg.view_radius_m)
        gt = ground_truth(robot, GraspPlanner(robot.grasp_config), {v.name: v.eye_base_m for v in vps})
        yield DiagPlant(world, robot, cfg, c, vps, gt, {g.id for g in gt if g.ripe_reachable})
