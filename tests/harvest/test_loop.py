"""The harvest loop with a small pure-Python robot: no MuJoCo, no models."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag import LABELS
from p2ag.decision.grasp import GraspConfig, GraspPlanner
from p2ag.decision.pick import PickModel
from p2ag.harvest.loop import HarvestLoop, LoopListener
from p2ag.harvest.policy import DirectPolicy, FailureMemory, MapPolicy
from p2ag.harvest.records import PickReport
from p2ag.harvest.robot import Robot
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.pipeline import FrameResult
from p2ag.types import CameraIntrinsics, Frame, FruitObservation, Instances

CAM = CameraIntrinsics(fx=100.0, fy=100.0, cx=31.5, cy=23.5, width=64, height=48)
PLANT = np.array([0.6, 0.0, 0.3])


class FakeRobot:
    """A robot whose camera sees a list of ideal spheres; the perception reads them off the pose."""

    def __init__(self, fruits, unreachable=(), fail_picks=()):
        self.fruits = dict(fruits)  # id -> (centre, radius, label)
        self.unreachable = set(unreachable)  # ids whose grasp the arm refuses
        self.fail_picks = set(fail_picks)  # ids whose attempts always miss
        self.grasp_config = GraspConfig()
        self.T = np.eye(4)
        self.executed: list[int] = []

    def move_camera(self, T_base_cam):
        self.T = np.asarray(T_base_cam, float).copy()
        return True

    def capture(self):
        return Frame(rgb=np.zeros((48, 64, 3), np.uint8), camera=CAM, T_base_cam=self.T.copy(), name="fake")

    def _at(self, T):
        p = np.asarray(T)[:3, 3]
        return min(self.fruits, key=lambda k: np.linalg.norm(self.fruits[k][0] - p))

    def can_reach(self, poses):
        return self._at(poses[-1]) not in self.unreachable

    def execute(self, plan):
        fid = self._at(plan.T_base_grasp)
        self.executed.append(fid)
        if fid in self.fail_picks:
            return PickReport("missed", "nothing came off")
        del self.fruits[fid]
        return PickReport("picked", "a fruit is between the fingers")


class FakePerception:
    description = "fake (true spheres)"

    def __init__(self, robot):
        self.robot = robot

    def process(self, frame, view=None):
        T = frame.T_base_cam
        obs = []
        for k, (fid, (c, r, label)) in enumerate(sorted(self.robot.fruits.items())):
            xyz_cam = (np.linalg.inv(T) @ np.r_[c, 1.0])[:3]
            probs = {lab: float(lab == label) for lab in LABELS}
            obs.append(FruitObservation(id=k, view=view, bbox_xyxy=np.array([0, 0, 10, 10], np.float32), score=1.0,
                                        area_px=300.0, centroid_px=np.array([5.0, 5.0]), depth_m=float(xyz_cam[2]), depth_source="centroid",
                                        xyz_camera_m=xyz_cam, xyz_base_m=np.asarray(c, float), width_m=2 * r,
                                        label=label, label_probs=probs))
        return FrameResult(frame, Instances.empty(48, 64), obs, {})


def always_pick_ripe() -> PickModel:
    """A pick model that says yes to every ripe fruit (the gate says no to the rest)."""
    return PickModel("test", ["depth_m"], [0.0], 5.0, [0.0], [1.0])


def sphere_fruits():
    return {1: (PLANT + [0.0, 0.10, 0.0], 0.03, "ripe"), 2: (PLANT + [0.0, -0.10, 0.05], 0.03, "ripe"),
            3: (PLANT + [0.02, 0.0, -0.12], 0.03, "unripe")}


def make_loop(robot, policy=None, max_cycles=8, listener=None):
    planner = GraspPlanner(robot.grasp_config)
    vps = quarter_sphere_viewpoints(PLANT, radius=0.4)
    policy = policy or MapPolicy(always_pick_ripe(), planner)
    return HarvestLoop(robot, FakePerception(robot), policy, vps, max_cycles=max_cycles, listener=listener)


def test_fake_robot_is_a_robot():
    assert isinstance(FakeRobot(sphere_fruits()), Robot)


def test_picks_every_ripe_fruit_then_no_pick_ends_the_plant():
    robot = FakeRobot(sphere_fruits())
    run = make_loop(robot).run()
    assert sorted(robot.executed) == [1, 2]
    assert run.picked == 2 and run.attempts == 2 and run.ended == "no pick"
    last = run.cycles[-1]
    assert not last.plan.pick and last.report is None and "ripe" in last.plan.reason
    assert set(robot.fruits) == {3}  # the unripe fruit is never attempted
    js = last.to_json()
    assert js["plan"]["pick"] is False and js["outcome"] is None


def test_a_refused_target_is_dropped_and_the_loop_decides_again():
    robot = FakeRobot(sphere_fruits(), unreachable={1})
    run = make_loop(robot).run()
    assert robot.executed == [2]
    assert len(run.cycles[0].refused) == 1 and run.cycles[0].report.picked  # one map fruit refused, then the other picked
    assert run.ended == "no pick" and 1 in robot.fruits


def test_a_target_that_failed_twice_is_not_tried_again():
    robot = FakeRobot(sphere_fruits(), fail_picks={1})
    run = make_loop(robot).run()
    assert robot.executed.count(1) == 2 and robot.executed.count(2) == 1
    statuses = [c.report.status for c in run.cycles if c.report]
    assert statuses.count("missed") == 2 and run.ended == "no pick"


def test_cycle_limit_ends_the_run():
    robot = FakeRobot(sphere_fruits(), fail_picks={1, 2})
    run = make_loop(robot, max_cycles=3).run()
    assert run.ended == "cycle limit" and len(run.cycles) == 3


def test_direct_policy_takes_the_nearest_ripe_fruit_from_the_centre():
    robot = FakeRobot(sphere_fruits())
    planner = GraspPlanner(robot.grasp_config)
    seen = []

    class Spy(LoopListener):
        def on_choice(self, cycle, look, choice):
            seen.append([c.name for c in look.captures])

    run = make_loop(robot, DirectPolicy(planner), listener=Spy()).run()
    assert seen and all(v == ["centre"] for v in seen)  # one look, from the centre
    assert sorted(robot.executed) == [1, 2] and run.ended == "no pick"
    assert "no ripe fruit" in run.cycles[-1].plan.reason


def test_failure_memory():
    m = FailureMemory()
    p = np.array([0.5, 0.0, 0.2])
    m.add(p)
    assert not m.given_up(p)
    m.add(p + 0.01)
    assert m.given_up(p) and not m.given_up(p + 0.1)


def test_pick_report_rejects_unknown_status():
    with pytest.raises(ValueError):
        PickReport("exploded", "?")


class OneWayBlockedRobot(FakeRobot):
    """Refuses the first approach direction it is asked about for each fruit, reaches the others."""

    def __init__(self, fruits):
        super().__init__(fruits)
        self.first_dir: dict[int, np.ndarray] = {}
        self.asked: list[tuple[int, np.ndarray]] = []

    def can_reach(self, poses):
        fid = self._at(poses[-1])
        d = np.asarray(poses[-1])[:3, 2]
        self.asked.append((fid, d))
        first = self.first_dir.setdefault(fid, d)
        return not np.allclose(d, first)


def test_another_approach_is_tried_before_the_target_is_dropped():
    robot = OneWayBlockedRobot(sphere_fruits())
    run = make_loop(robot).run()
    assert sorted(robot.executed) == [1, 2]  # both ripe fruit picked, each from its second direction
    assert all(c.refused == [] for c in run.cycles)
    assert "another approach" in run.cycles[0].plan.reason


class ManyWaysBlockedRobot(FakeRobot):
    """Refuses the first ``n`` approach directions it is asked about for each fruit, reaches the others."""

    def __init__(self, fruits, n):
        super().__init__(fruits)
        self.n = n
        self.refused: dict[int, list[np.ndarray]] = {}

    def can_reach(self, poses):
        fid = self._at(poses[-1])
        d = np.asarray(poses[-1])[:3, 2]
        seen = self.refused.setdefault(fid, [])
        if any(np.allclose(d, r) for r in seen):
            return False
        if len(seen) < self.n:
            seen.append(d)
            return False
        return True


def test_up_to_max_alternatives_other_approaches_are_tried():
    """The arm's IK refuses 6 directions to each fruit: the default 16 alternatives find a seventh, 4 do not."""
    robot = ManyWaysBlockedRobot(sphere_fruits(), n=6)
    run = make_loop(robot).run()
    assert sorted(robot.executed) == [1, 2] and all(c.refused == [] for c in run.cycles)
    robot = ManyWaysBlockedRobot(sphere_fruits(), n=6)
    loop = make_loop(robot)
    loop.max_alternatives = 4
    run = loop.run()
    assert robot.executed == [] and run.cycles[0].refused != []


def test_a_second_attempt_after_a_miss_comes_from_another_direction():
    robot = FakeRobot(sphere_fruits(), fail_picks={1})
    dirs = []

    class Spy(LoopListener):
        def on_choice(self, cycle, look, choice):
            if choice.plan.pick:
                dirs.append((robot._at(choice.plan.T_base_grasp), np.asarray(choice.plan.approach_dir_base)))

    make_loop(robot, listener=Spy()).run()
    tries = [d for fid, d in dirs if fid == 1]
    assert len(tries) == 2 and not np.allclose(tries[0], tries[1])


class PlanRecorder(LoopListener):
    def __init__(self):
        self.choices = []

    def on_choice(self, cycle, look, choice):
        self.choices.append((len(look.semantic_map.fruits()), choice))


def crowded_truss(front_label):
    """Fruit 1, and fruit 2 just in front of it (towards the arm), on its only approach line."""
    return {1: (PLANT.copy(), 0.03, "ripe"), 2: (PLANT + [-0.065, 0.0, 0.0], 0.03, front_label)}


def radial_only_robot(fruits):
    robot = FakeRobot(fruits)
    robot.grasp_config = GraspConfig(extra_azimuths_deg=(), extra_elevations_deg=())  # the radial and the views' approaches
    return robot


def test_the_ripe_blocker_goes_first_and_the_next_look_frees_the_fruit_behind_it():
    robot = radial_only_robot(crowded_truss("ripe"))
    rec = PlanRecorder()
    run = make_loop(robot, listener=rec).run()
    assert robot.executed == [2, 1] and run.picked == 2 and run.ended == "no pick"
    (n0, first), (n1, second) = rec.choices[:2]
    assert n0 == 2 and "in the way of fruit" in first.plan.reason
    assert first.decision.crowded and all(c.freeable for c in first.decision.crowded.values())
    assert n1 == 1 and second.plan.pick  # a fresh look after the pick: the map holds only the fruit left
    (crowd,) = run.cycles[0].to_json()["crowded"]
    assert crowd["freeable"] and crowd["blockers"] == [first.plan.fruit_id] and crowd["clearance_m"] < 0
    assert run.cycles[1].to_json()["crowded"] == []


def test_a_fruit_behind_an_unripe_one_is_never_pushed_through():
    robot = radial_only_robot(crowded_truss("unripe"))
    rec = PlanRecorder()
    run = make_loop(robot, listener=rec).run()
    assert robot.executed == [] and run.ended == "no pick"
    dec = rec.choices[-1][1].decision
    assert len(dec.blocked) == 1 and "blocked" in rec.choices[-1][1].plan.reason
    (crowd,) = dec.crowded.values()
    assert not crowd.freeable and len(crowd.blockers) == 1
