"""The confirming look before the grasp, with the pure-Python robot of test_loop."""

from __future__ import annotations

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.harvest.confirm import ConfirmingLook
from p2ag.harvest.loop import HarvestLoop
from p2ag.harvest.policy import MapPolicy
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints

from .test_loop import PLANT, FakePerception, FakeRobot, always_pick_ripe, sphere_fruits


class CloseUpPerception(FakePerception):
    """The fake perception, except that the close-up ("confirm") view sees what ``close_up`` says:
    fruit id -> None (not there), a label, or an offset of its centre."""

    def __init__(self, robot, close_up):
        super().__init__(robot)
        self.close_up = close_up
        self.looks = 0

    def process(self, frame, view=None):
        res = super().process(frame, view)
        eye = np.asarray(frame.T_base_cam)[:3, 3]
        for fid, o in zip(sorted(self.robot.fruits), res.observations):
            c, r, _ = self.robot.fruits[fid]
            ray = (c - eye) / np.linalg.norm(c - eye)
            o.xyz_base_m = np.asarray(c, float) - r * ray  # the visible surface point: the map puts the centre back at c
            o.valid_depth_px = int(o.area_px)  # depth over the whole mask: a well-supported detection
        if view != "confirm":
            return res
        self.looks += 1
        ids = sorted(self.robot.fruits)
        keep = []
        for fid, o in zip(ids, res.observations):
            what = self.close_up.get(fid, "same")
            if what is None:
                continue
            c, r, _ = self.robot.fruits[fid]
            z = float((np.linalg.inv(frame.T_base_cam) @ np.r_[c, 1.0])[2])
            o.area_px = o.valid_depth_px = float(np.pi * (frame.camera.fx * r / z) ** 2)  # the whole fruit shows
            if isinstance(what, tuple) and what[0] == "partial":  # ("partial", share, label): only a part shows
                o.area_px = o.valid_depth_px = what[1] * o.area_px
                o.label, o.label_probs = what[2], {k: float(k == what[2]) for k in o.label_probs}
            elif isinstance(what, tuple) and what[0] == "score":  # ("score", s): the close-up's detection is unsure
                o.score = float(what[1])
            elif isinstance(what, tuple):  # ("width", metres): the close-up measures another size
                o.width_m = float(what[1])
            elif isinstance(what, str) and what != "same":
                o.label, o.label_probs = what, {k: float(k == what) for k in o.label_probs}
            elif not isinstance(what, str):
                o.xyz_base_m = o.xyz_base_m + np.asarray(what, float)
            keep.append(o)
        res.observations = keep
        return res


class DepthRobot(FakeRobot):
    """The fake robot whose frames carry depth: ``near_m`` everywhere in the close-up (a leaf just in
    front of the camera), or far background (nothing in front of the fruit) when ``near_m`` is None."""

    def __init__(self, fruits, near_m=None):
        super().__init__(fruits)
        self.near_m = near_m

    def capture(self):
        f = super().capture()
        d = np.full((f.camera.height, f.camera.width), 3.0 if self.near_m is None else self.near_m, np.float32)
        return type(f)(rgb=f.rgb, camera=f.camera, depth_m=d, T_base_cam=f.T_base_cam, name=f.name)


def loop_with(robot, close_up):
    planner = GraspPlanner(robot.grasp_config)
    perception = CloseUpPerception(robot, close_up)
    policy = MapPolicy(always_pick_ripe(), planner)
    vps = quarter_sphere_viewpoints(PLANT, radius=0.4)
    return HarvestLoop(robot, perception, policy, vps, max_cycles=6, confirm=ConfirmingLook(perception)), perception


def test_a_target_the_close_up_does_not_show_ripe_or_at_all_is_dropped():
    robot = FakeRobot(sphere_fruits())
    loop, perception = loop_with(robot, {1: "half_ripe", 2: None})
    run = loop.run()
    assert robot.executed == []  # neither is grasped
    assert perception.looks >= 2 and run.ended == "no pick"
    reasons = [d["reason"] for c in run.cycles for d in c.dropped]
    assert any("does not show it ripe" in r for r in reasons) and any("no fruit" in r or "shows no fruit" in r for r in reasons)
    js = run.cycles[0].to_json()
    assert js["dropped_at_confirming_look"] and js["confirm"]["ok"] is False


def test_a_confirmed_target_is_picked_with_the_grasp_refined_from_the_close_up():
    robot = FakeRobot(sphere_fruits())
    offset = np.array([0.0, 0.0, 0.008])
    loop, _ = loop_with(robot, {1: offset, 2: offset})
    look = loop.look()
    choice, _ = loop.decide(look)
    before = np.asarray(choice.plan.grasp_center_base_m, float).copy()
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and not dropped
    moved = np.asarray(after.plan.grasp_center_base_m) - before
    assert 0.005 < moved[2] < 0.011 and np.allclose(moved[:2], 0, atol=2e-3)  # toward the close-up, by about its offset
    assert np.allclose(after.plan.T_base_grasp[:3, 3] - choice.plan.T_base_grasp[:3, 3], moved)
    assert np.allclose(after.plan.T_base_grasp[:3, :3], choice.plan.T_base_grasp[:3, :3])
    run = loop.run()
    assert sorted(robot.executed) == [1, 2] and run.picked == 2


def test_the_look_goes_through_the_robot_protocol():
    robot = FakeRobot(sphere_fruits())
    loop, _ = loop_with(robot, {})
    look = loop.look()
    choice, _ = loop.decide(look)
    conf = loop.confirm.check(robot, choice.plan)
    # the camera stood behind the pre-grasp pose, on the approach line, looking at the target
    eye = robot.T[:3, 3]
    a = np.asarray(choice.plan.approach_dir_base)
    to_target = np.asarray(choice.plan.grasp_center_base_m) - eye
    assert np.allclose(to_target / np.linalg.norm(to_target), a, atol=1e-6)
    assert np.allclose(robot.T[:3, 2], a, atol=1e-6) and conf.ok


def test_the_close_up_radius_sets_the_opening_and_one_too_big_drops_the_target():
    robot = FakeRobot(sphere_fruits())  # every fruit 3 cm in radius
    loop, _ = loop_with(robot, {1: ("width", 0.08), 2: ("width", 0.08)})
    look = loop.look()
    choice, _ = loop.decide(look)
    assert abs(choice.plan.target_radius_m - 0.03) < 1e-6
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and not dropped and abs(conf.radius_m - 0.04) < 1e-6
    assert abs(after.plan.target_radius_m - 0.04) < 1e-6  # the fingers open for what the close-up saw
    loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("width", 0.12), 2: ("width", 0.12)})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert {d["fruit_id"] for d in dropped} == {f.id for f in look.semantic_map.fruits() if f.label == "ripe"}
    assert all("not what the gripper holds" in d["reason"] for d in dropped) and not after.plan.pick
    # a smaller close-up radius never narrows the fingers
    loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("width", 0.03), 2: ("width", 0.03)})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, _, conf = loop.confirmed(look, choice, [])
    assert conf.ok and abs(conf.radius_m - 0.015) < 1e-6 and abs(after.plan.target_radius_m - 0.03) < 1e-6
    # within min_radius_change_m the map's radius stays
    loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("width", 0.064), 2: ("width", 0.064)})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, _, conf = loop.confirmed(look, choice, [])
    assert conf.ok and abs(after.plan.target_radius_m - 0.03) < 1e-6


def test_a_wider_close_up_is_checked_again_against_the_map():
    """The fingers open for the close-up's radius: a neighbour beside the pads that was clear of
    them for the map's radius is in the way of the wider ones."""
    from dataclasses import replace

    robot = FakeRobot({1: (PLANT + [0.0, 0.10, 0.0], 0.03, "ripe")})
    loop, _ = loop_with(robot, {})
    choice, _ = loop.decide(loop.look())
    x = np.asarray(choice.plan.T_base_grasp)[:3, 0]  # the fingers close along the tool's x
    robot.fruits[2] = (robot.fruits[1][0] + 0.093 * x, 0.03, "unripe")
    look = loop.look()
    (target,) = [f for f in look.semantic_map.fruits() if f.label == "ripe"]
    plan = replace(choice.plan, fruit_id=target.id)
    assert loop.still_clear(look, plan)  # the map's radius: 8 mm to spare
    assert loop.still_clear(look, replace(plan, target_radius_m=0.031))
    assert not loop.still_clear(look, replace(plan, target_radius_m=0.045))


def test_a_close_up_blocked_by_a_leaf_goes_on_with_the_map_and_an_open_one_that_shows_nothing_drops():
    # a leaf 5 cm in front of the camera hides the whole target: no evidence that the fruit is not there
    robot = DepthRobot(sphere_fruits(), near_m=0.05)
    loop, _ = loop_with(robot, {1: None, 2: None})
    look = loop.look()
    choice, _ = loop.decide(look)
    before = np.asarray(choice.plan.grasp_center_base_m, float).copy()
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and not dropped and "blocked" in conf.reason and conf.blocked_share > 0.99
    assert np.allclose(after.plan.grasp_center_base_m, before)  # nothing seen: the map's estimate, unrefined
    assert conf.to_json()["blocked_share"] == 1.0
    # a target the map saw in fewer views than min_map_views must show in the close-up, blocked or not
    target = next(f for f in look.semantic_map.fruits() if f.id == choice.plan.fruit_id)
    strict = ConfirmingLook(loop.confirm.perception, min_map_views=target.n_views + 1)
    assert loop.confirm.check(robot, choice.plan, target).ok
    assert not strict.check(robot, choice.plan, target).ok
    run = loop.run()
    assert sorted(robot.executed) == [1, 2]
    # the same look with nothing in front of the fruit (far background) and no fruit seen: dropped
    robot = DepthRobot(sphere_fruits(), near_m=None)
    loop, _ = loop_with(robot, {1: None, 2: None})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert not conf.ok and conf.blocked_share == 0.0 and len(dropped) >= 1 and not after.plan.pick
    assert loop.run().picked == 0 and robot.executed == []
    # no depth readings at all (stereo holes, which phantom fruit are made of) are not a leaf: dropped too
    robot = DepthRobot(sphere_fruits(), near_m=float("nan"))
    loop, _ = loop_with(robot, {1: None, 2: None})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert not conf.ok and conf.blocked_share == 0.0 and not after.plan.pick


def test_a_close_up_that_sees_too_little_of_the_target_does_not_judge_its_ripeness():
    robot = FakeRobot(sphere_fruits())
    loop, _ = loop_with(robot, {1: ("partial", 0.3, "half_ripe"), 2: ("partial", 0.3, "half_ripe")})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and not dropped and "too little" in conf.reason and abs(conf.visibility - 0.3) < 0.02
    # most of it shows, and it is not ripe: dropped
    loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("partial", 0.8, "half_ripe"), 2: ("partial", 0.8, "half_ripe")})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert not conf.ok and "does not show it ripe" in conf.reason and abs(conf.visibility - 0.8) < 0.02


def test_an_unsure_close_up_detection_still_confirms_the_target():
    """The map leaves out unsure detections seen in one view only (MapConfig.min_single_view_score);
    the close-up is one view aimed at a fruit the map holds, and keeps them."""
    from p2ag.mapping.semantic_map import MapConfig

    score = MapConfig().min_single_view_score - 0.1
    loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("score", score), 2: ("score", score)})
    look = loop.look()
    choice, _ = loop.decide(look)
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and conf.reason == "confirmed" and not dropped


def test_a_close_up_that_sees_a_part_of_the_target_keeps_the_maps_grasp_centre():
    """A close-up fruit under half the plan's radius is the part a leaf leaves to see: its centre
    lies toward that part, so the grasp does not move to it; at half or more it does."""
    moved = {}
    for width in (0.024, 0.036):  # close-up radius 1.2 cm (under half of 3 cm) and 1.8 cm
        loop, _ = loop_with(FakeRobot(sphere_fruits()), {1: ("width", width), 2: ("width", width)})
        look = loop.look()
        choice, _ = loop.decide(look)
        before = np.asarray(choice.plan.grasp_center_base_m, float).copy()
        after, dropped, conf = loop.confirmed(look, choice, [])
        assert conf.ok and not dropped and abs(conf.radius_m - width / 2) < 1e-6 and conf.offset_m > 0.005
        assert abs(after.plan.target_radius_m - 0.03) < 1e-6  # a smaller close-up never narrows the fingers
        moved[width] = float(np.linalg.norm(np.asarray(after.plan.grasp_center_base_m) - before))
        assert ("sees a part" in conf.reason) == (width == 0.024)
    assert moved[0.024] == 0.0 and moved[0.036] > 0.005
