"""Closed-loop harvest in the simulator: one grasp on an easy fruit, and the whole loop."""

from __future__ import annotations



import numpy as np  # noqa: E402
import pytest  # noqa: E402

mujoco = pytest.importorskip("mujoco")

from p2ag.decision.grasp import GraspPlanner  # noqa: E402
from p2ag.decision.pick import default_pick_model  # noqa: E402
from p2ag.evaluation.trial import run_trial  # noqa: E402
from p2ag.harvest.robot import Robot  # noqa: E402
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints  # noqa: E402
from p2ag.sim.oracle import ground_truth, score_pick  # noqa: E402
from p2ag.sim.plant import generate_plant  # noqa: E402
from p2ag.sim.config import HarvestConfig  # noqa: E402
from p2ag.sim.robot import SimRobot  # noqa: E402
from p2ag.sim.scene import SimWorld  # noqa: E402
from p2ag.types import Fruit  # noqa: E402

EASY_SEED = 0  # plant 0 has a ripe, reachable fruit whose approach is well clear (asserted below)


def easy_plant(seed: int = EASY_SEED):
    world = SimWorld(generate_plant(seed), scene_seed=seed)
    robot = SimRobot(world, HarvestConfig(), seed=seed)
    planner = GraspPlanner(robot.grasp_config)
    vps = {v.name: v.eye_base_m for v in quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.45)}
    gt = ground_truth(robot, planner, vps)
    easy = [g for g in gt if g.pickable and g.clearance_m > 0.005]
    assert easy, f"plant {seed} no longer has an easy ripe fruit: pick another fixed seed"
    return world, robot, planner, vps, gt, max(easy, key=lambda g: g.clearance_m)


def true_plan(planner, gt, target, vps):
    """The planner's plan for ``target`` on the true fruit geometry."""
    fruits = [Fruit(id=g.id, center_base_m=g.center, radius_m=g.radius, label=g.cls, label_probs={}) for g in gt]
    return planner.plan(next(f for f in fruits if f.id == target.id), 1.0, fruits, vps)


def assert_refused_without_moving(robot, plan, words: str) -> None:
    """``robot.execute(plan)`` refuses with ``words`` in its reason, and neither moves the arm nor simulates."""
    q = robot.world.arm_qpos()
    report = robot.execute(plan)
    assert report.status == "refused" and words in report.reason, report.reason
    assert robot.last_pick is None and np.allclose(robot.world.arm_qpos(), q)


def test_sim_robot_is_a_robot():
    with SimWorld(generate_plant(1), scene_seed=1, max_size=(320, 240)) as world:
        assert isinstance(SimRobot(world), Robot)


def test_the_approach_turns_and_tilts_of_the_harvest_config_reach_the_robots_planner():
    with SimWorld(generate_plant(1), scene_seed=1, max_size=(320, 240)) as world:
        own = SimRobot(world).grasp_config
        assert max(own.extra_azimuths_deg) == 80.0 and max(own.extra_elevations_deg) == 30.0
        cfg = HarvestConfig(approach_azimuths_deg=(-40, 40), approach_elevations_deg=(-15,))
        g = SimRobot(world, cfg).grasp_config
        assert g.extra_azimuths_deg == (-40.0, 40.0) and g.extra_elevations_deg == (-15.0,)
        assert g.reach_max_m == own.reach_max_m  # the arm's limits are the simulated arm's either way


def test_grasp_of_an_easy_fruit_detaches_it_and_nothing_else():
    world, robot, planner, vps, gt, target = easy_plant()
    try:
        plan = true_plan(planner, gt, target, vps)
        assert plan.pick and plan.reachable
        assert robot.can_reach([plan.T_base_pregrasp, plan.T_base_grasp])
        before = robot.hw.fruit_center(target.id)
        report = robot.execute(plan)
        assert report.status == "picked", report.reason
        out = score_pick(robot.last_pick, target.id)
        assert out["success"], out["reason"]
        assert out["knocked_off"] == []
        assert [d["fruit"] for d in out["detached"]] == [target.id]
        assert np.linalg.norm(np.array(out["target_in_tool_m"])) < 0.02  # between the pads after the retreat
        assert target.id in robot.removed and all(robot.hw.attached(g.id) for g in gt if g.id != target.id)
        assert np.linalg.norm(before - target.center) < 1e-9
    finally:
        world.close()


def test_an_unreachable_plan_is_refused_without_moving():
    world, robot, planner, vps, gt, target = easy_plant()
    try:
        plan = true_plan(planner, gt, target, vps)
        far = plan.T_base_grasp.copy()
        far[:3, 3] += [3.0, 0.0, 0.0]
        assert not robot.can_reach([far])
        plan.T_base_pregrasp = far
        assert_refused_without_moving(robot, plan, "out of reach")
    finally:
        world.close()


def _tool_positions(robot, path):
    """Where the grasp site is at each joint configuration of ``path`` (the arm restored after)."""
    q0, out = robot.world.arm_qpos(), []
    for q in path:
        robot.world.set_arm_qpos(q)
        mujoco.mj_kinematics(robot.world.model, robot.world.data)
        out.append(robot.world.site_pose(robot.hw.grasp_site)[:3, 3].copy())
    robot.world.set_arm_qpos(q0)
    return np.array(out)


def test_the_approach_is_a_straight_tool_line_and_a_configuration_change_is_refused(monkeypatch):
    from p2ag.sim import robot as sim_robot

    world, robot, planner, vps, gt, target = easy_plant()
    try:
        plan = true_plan(planner, gt, target, vps)
        path, why = robot.line_path([plan.T_base_pregrasp, plan.T_base_grasp])
        assert path is not None and why == ""
        a, b = plan.T_base_pregrasp[:3, 3], plan.T_base_grasp[:3, 3]
        assert len(path) - 1 == int(np.ceil(np.linalg.norm(b - a) / sim_robot.LINE_STEP_M))  # a waypoint every cm
        pts = _tool_positions(robot, path)
        u = (b - a) / np.linalg.norm(b - a)
        off_line = np.linalg.norm((pts - a) - np.outer((pts - a) @ u, u), axis=1)
        assert off_line.max() < 0.002 and np.linalg.norm(pts[0] - a) < 0.002 and np.linalg.norm(pts[-1] - b) < 0.002
        steps = np.abs(np.diff(np.array(path), axis=0)).max()
        assert steps <= sim_robot.MAX_JOINT_STEP_RAD
        # an arm that may move its joints much less than this between waypoints cannot follow the line, even with
        # the steps halved four times: refused, not swung
        monkeypatch.setattr(sim_robot, "MAX_JOINT_STEP_RAD", steps / 64)
        assert not robot.can_reach([plan.T_base_pregrasp, plan.T_base_grasp])
        assert_refused_without_moving(robot, plan, "change its configuration")
    finally:
        world.close()


@pytest.mark.slow
def test_harvest_loop_picks_on_an_easy_plant_until_no_pick():
    rec = run_trial(EASY_SEED, default_pick_model(), "gt", HarvestConfig(max_cycles=6)).to_json()
    assert rec["ripe_reachable"] >= 1
    assert rec["successes"] >= 1 and rec["picked_ripe_reachable"] >= 1
    cls = {g["id"]: g["cls"] for g in rec["gt"]}
    targets = [c["outcome"]["target_gt"] for c in rec["cycles"] if c["outcome"]]
    assert targets and all(cls.get(t) == "ripe" for t in targets)  # only ripe fruit are ever attempted
    assert rec["map"]["n_matched"] == rec["map"]["n_gt_visible"]
    assert np.median(rec["map"]["pos_err_m"]) < 0.005
    last = rec["cycles"][-1]
    assert not last["plan"]["pick"] or len(rec["cycles"]) == 6  # the loop ends on "no pick"


def test_losses_name_every_ripe_reachable_fruit_not_picked():
    from p2ag.evaluation.harvest_metrics import LOSS_REASONS, harvest_summary

    record = run_trial(EASY_SEED, default_pick_model(), "gt", HarvestConfig(max_cycles=1))
    trial = record.to_json(with_pick_rows=False)
    assert trial["ripe_reachable"] >= 2  # one cycle cannot pick them all: the rest are lost to the cycle limit
    losses = trial["losses"]
    assert set(losses) == set(LOSS_REASONS)
    assert sum(losses.values()) == trial["ripe_reachable"] - trial["picked_ripe_reachable"]
    assert losses["loop_ended"] >= 1
    assert set(trial["loss_by_fruit"].values()) <= set(LOSS_REASONS)
    assert harvest_summary([record])["losses"] == losses and harvest_summary([record])["ripe_left"] == trial["ripe_left"]
    assert sum(trial["wrong_pick_kinds"].values()) == trial["wrong_picks"]


def test_wrong_pick_kinds():
    from p2ag.evaluation.trial import wrong_pick_kind
    from p2ag.sim.oracle import GTFruit

    g = GTFruit(1, "ripe", np.zeros(3), 0.03, reachable=False, clearance_m=0.01, graspable=True)
    assert wrong_pick_kind(None) == "no_fruit" and wrong_pick_kind(g) == "ripe_out_of_reach"
    g.cls = "half_ripe"
    assert wrong_pick_kind(g) == "half_ripe"


def test_the_confirming_look_takes_its_refine_share_from_the_harvest_config(monkeypatch):
    import dataclasses

    import p2ag.evaluation.trial as trial_mod
    from p2ag.harvest.confirm import ConfirmingLook

    seen = {}

    class Stop(Exception):
        pass

    def fake(perceive, **kw):
        seen.update(kw)
        raise Stop

    assert HarvestConfig().confirm_min_refine_radius_share == 0.5  # ConfirmingLook's own default
    assert ConfirmingLook.__init__.__defaults__[-1] == 0.5
    monkeypatch.setattr(trial_mod, "ConfirmingLook", fake)
    cfg = dataclasses.replace(HarvestConfig(), confirm_min_refine_radius_share=0.0)
    with pytest.raises(Stop):
        run_trial(EASY_SEED, default_pick_model(), "gt", cfg, mode="map")
    assert seen["min_refine_radius_share"] == 0.0
