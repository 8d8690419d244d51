"""Closed-loop harvest in the simulator: one grasp on an easy fruit, and the whole loop."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

mujoco = pytest.importorskip("mujoco")

from p2ag.decision.grasp import GraspPlanner  # noqa: E402
from p2ag.decision.pick import default_pick_model  # noqa: E402
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints  # noqa: E402
from p2ag.sim.harvest import HarvestConfig, HarvestWorld, Perception, execute_pick, ground_truth, harvest_plant, sim_grasp_config  # noqa: E402
from p2ag.sim.plant import generate_plant  # noqa: E402
from p2ag.sim.scene import SimWorld  # noqa: E402
from p2ag.types import Fruit  # noqa: E402


def easy_plant(max_seed: int = 12):
    """The first plant seed with a ripe, reachable fruit whose approach is well clear."""
    planner = GraspPlanner(sim_grasp_config())
    for seed in range(max_seed):
        world = SimWorld(generate_plant(seed), scene_seed=seed)
        hw = HarvestWorld(world, HarvestConfig())
        vps = {v.name: v.eye_base_m for v in quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.45)}
        gt = ground_truth(hw, planner, vps)
        easy = [g for g in gt if g.pickable and g.clearance_m > 0.005]
        if easy:
            return seed, world, hw, planner, vps, gt, max(easy, key=lambda g: g.clearance_m)
        world.close()
    pytest.skip(f"no plant with an easy ripe fruit among seeds 0..{max_seed - 1}")


def test_grasp_of_an_easy_fruit_detaches_it_and_nothing_else():
    seed, world, hw, planner, vps, gt, target = easy_plant()
    try:
        fruits = [Fruit(id=g.id, center_base_m=g.center, radius_m=g.radius, label=g.cls, label_probs={}) for g in gt]
        plan = planner.plan(next(f for f in fruits if f.id == target.id), 1.0, fruits, vps)
        assert plan.pick and plan.reachable
        before = hw.fruit_center(target.id)
        out = execute_pick(hw, plan, target.id)
        assert out.success, out.reason
        assert out.knocked_off == []
        assert [d["fruit"] for d in out.detached] == [target.id]
        assert np.linalg.norm(np.array(out.target_in_tool_m)) < 0.02  # between the pads after the retreat
        assert not hw.attached(target.id) and all(hw.attached(g.id) for g in gt if g.id != target.id)
        assert np.linalg.norm(before - target.center) < 1e-9
    finally:
        world.close()


@pytest.mark.slow
def test_harvest_loop_picks_on_an_easy_plant_until_no_pick():
    seed, world, hw, *_ = easy_plant()
    world.close()
    rec = harvest_plant(seed, default_pick_model(), Perception("gt"), HarvestConfig(max_cycles=6))
    assert rec["ripe_reachable"] >= 1
    assert rec["successes"] >= 1 and rec["picked_ripe_reachable"] >= 1
    cls = {g["id"]: g["cls"] for g in rec["gt"]}
    targets = [c["outcome"]["target_gt"] for c in rec["cycles"] if c["outcome"]]
    assert targets and all(cls.get(t) == "ripe" for t in targets)  # only ripe fruit are ever attempted
    assert rec["map"]["n_matched"] == rec["map"]["n_gt_visible"]
    assert np.median(rec["map"]["pos_err_m"]) < 0.005
    last = rec["cycles"][-1]
    assert not last["plan"]["pick"] or len(rec["cycles"]) == 6  # the loop ends on "no pick"
