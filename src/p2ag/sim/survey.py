"""Surveys of simulated plants: labelled rows for the pick models (``p2ag train pick``).

One look at a fresh plant (the config's viewpoint source, :func:`~p2ag.harvest.viewpoints.observe_source`,
with the :class:`~p2ag.sim.robot.SimRobot`: by default the four quarter-sphere views), no picking; each
map fruit is matched to the true fruit it stands for (:mod:`p2ag.sim.oracle`) and labelled "should
pick" when that fruit is ripe, within the arm's reach (IK) and not blocked for the gripper. Plants
take the depth modes in turn, then the next perception, then the next foliage level, so that every
(foliage, perception, depth) triple gets about the same number of plants. A foliage level can have
its own viewpoint source (``views_by_foliage``: crowded plants are looked at as the harvest looks at
them, with planned views).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import decide, fallback_model
from p2ag.harvest.viewpoints import make_viewpoint_source, observe_source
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
    with SimWorld(generate_plant(plant_seed, foliage=cfg.foliage), scene_seed=cfg.scene_seed if cfg.scene_seed is not None else plant_seed) as world:
        robot = SimRobot(world, cfg, seed=int(np.random.SeedSequence([int(plant_seed), 0x5E]).generate_state(1)[0]))
        planner = GraspPlanner(robot.grasp_config)
        vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
        view_positions = {v.name: v.eye_base_m for v in vps}
        gt = ground_truth(robot, planner, view_positions)
        perc = make_perception(perception, robot, pipeline)
        source = make_viewpoint_source(cfg.viewpoints, world.plant.centroid_base_m, robot, radius=cfg.view_radius_m,
                                       max_views=cfg.max_views, seed=int(plant_seed))
        look = observe_source(robot, perc, source, seed=int(plant_seed))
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
                 progress: Callable[[int], None] | None = None, pipeline: Pipeline | None = None,
                 foliage: Sequence[str] = ("normal",),
                 views_by_foliage: Mapping[str, tuple[str, int | None]] | None = None) -> list[dict[str, Any]]:
    """Survey each plant once; ``perception`` is ``gt``, ``pipeline`` or a sequence of them, ``foliage``
    one or more levels (see the module doc); ``views_by_foliage``: level -> (viewpoint source, max
    views), the quarter sphere for a level not named."""
    kinds = [perception] if isinstance(perception, str) else list(perception)
    levels = list(foliage)
    views = dict(views_by_foliage or {})
    rows: list[dict[str, Any]] = []
    for k, s in enumerate(seeds):
        level = levels[(k // (len(depth_modes) * len(kinds))) % len(levels)]
        source, max_views = views.get(level, ("quarter-sphere", None))
        cfg = HarvestConfig(depth_mode=depth_modes[k % len(depth_modes)], foliage=level, viewpoints=source, max_views=max_views)
        kind = kinds[(k // len(depth_modes)) % len(kinds)]
        out = survey_plant(int(s), kind, cfg, pipeline=pipeline)
        for r in out["rows"]:
            r["depth_mode"] = cfg.depth_mode
            r["perception"] = kind
            r["foliage"] = level
        rows.extend(out["rows"])
        if progress:
            progress(k + 1)
    return rows


