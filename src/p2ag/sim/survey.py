"""Surveys of simulated plants: labelled rows for the pick models (``p2ag train pick``).

One four-view look at a fresh plant (:func:`~p2ag.harvest.observe.observe_views` with the
:class:`~p2ag.sim.robot.SimRobot`), no picking; each map fruit is matched to the true fruit it
stands for (:mod:`p2ag.sim.oracle`) and labelled "should pick" when that fruit is ripe, within
the arm's reach (IK) and not blocked for the gripper. Plants take the depth modes in turn, then
the next perception, so that every (perception, depth) pair gets about the same number of plants.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import decide, fallback_model
from p2ag.harvest.observe import observe_views
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.pipeline import Pipeline
from p2ag.sim.oracle import ground_truth, match_to_gt
from p2ag.sim.plant import generate_plant
from p2ag.sim.config import HarvestConfig
from p2ag.sim.perception import make_perception
from p2ag.sim.robot import SimRobot
from p2ag.sim.scene import SimWorld

def survey_plant(plant_seed: int, perception: str, config: HarvestConfig | None = None,
                 pipeline: Pipeline | None = None) -> dict[str, Any]:
    """One look at plant ``plant_seed`` with perception ``gt`` or ``pipeline``; returns
    ``{"rows": [{"plant", "features", "label", "y", "gt_id"}], "gt": [...]}``."""
    cfg = config or HarvestConfig()
    with SimWorld(generate_plant(plant_seed), scene_seed=cfg.scene_seed if cfg.scene_seed is not None else plant_seed) as world:
        robot = SimRobot(world, cfg, seed=int(np.random.SeedSequence([int(plant_seed), 0x5E]).generate_state(1)[0]))
        planner = GraspPlanner(robot.grasp_config)
        vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
        view_positions = {v.name: v.eye_base_m for v in vps}
        gt = ground_truth(robot, planner, view_positions)
        perc = make_perception(perception, robot, pipeline)
        look = observe_views(robot, perc, vps, seed=int(plant_seed))
        fruits = look.semantic_map.fruits()
        dec = decide(fruits, fallback_model("extended"), planner, view_positions)
        match = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
        gt_by_idx = {i: gt[j] for i, j, _ in match.pairs}
        rows = []
        for i, f in enumerate(fruits):
            g = gt_by_idx.get(i)
            rows.append({"plant": int(plant_seed), "features": dec.features[f.id], "label": f.label,
                         "y": int(g.pickable) if g else 0, "ripe_reachable": int(g.ripe_reachable) if g else 0,
                         "gt_cls": None if g is None else g.cls, "graspable": bool(g.graspable) if g else False,
                         "gt_id": None if g is None else g.id})
        return {"rows": rows, "gt": [g.to_json() for g in gt]}


def collect_rows(seeds: Sequence[int], perception: str | Sequence[str], depth_modes: Sequence[str] = ("ideal", "stereo"),
                 progress: Callable[[int], None] | None = None, pipeline: Pipeline | None = None) -> list[dict[str, Any]]:
    """Survey each plant once; ``perception`` is ``gt``, ``pipeline`` or a sequence of them (see the module doc)."""
    kinds = [perception] if isinstance(perception, str) else list(perception)
    rows: list[dict[str, Any]] = []
    for k, s in enumerate(seeds):
        cfg = HarvestConfig(depth_mode=depth_modes[k % len(depth_modes)])
        kind = kinds[(k // len(depth_modes)) % len(kinds)]
        out = survey_plant(int(s), kind, cfg, pipeline=pipeline)
        for r in out["rows"]:
            r["depth_mode"] = cfg.depth_mode
            r["perception"] = kind
        rows.extend(out["rows"])
        if progress:
            progress(k + 1)
    return rows


