"""The paper's grasp formula on hand-computed cases, and the poses built from it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from p2ag.decision.grasp import GraspConfig, GraspPlanner, approach_angle, paper_grasp_center, tool_pose
from p2ag.types import Fruit


@pytest.mark.parametrize(
    "angle, expected",
    [
        (0.0, [0.50, 0.03, 0.80]),  # factor_y = cos 0 = 1: all of w/2 along +y
        (math.pi / 2, [0.53, 0.00, 0.80]),  # factor_x = sin 90 = 1: all along +x
        (math.pi / 6, [0.50 + 0.5 * 0.03, 0.03 * math.sqrt(3) / 2, 0.80]),  # sin 30 = 0.5, cos 30 = 0.866
        (math.pi, [0.50, -0.03, 0.80]),
    ],
)
def test_paper_formula_hand_computed(angle, expected):
    got = paper_grasp_center([0.50, 0.00, 0.80], 0.06, angle)
    assert np.allclose(got, expected, atol=1e-12)
    assert got[2] == 0.80  # z normal to the ground: unchanged


def test_angle_of_a_direction_round_trips_through_the_formula():
    d = np.array([0.6, 0.8, 0.0])
    a = approach_angle(d)
    assert math.isclose(math.sin(a), 0.6) and math.isclose(math.cos(a), 0.8)
    assert np.allclose(paper_grasp_center([0, 0, 1], 0.1, a), [0.03, 0.04, 1.0])


def test_tool_pose_axes():
    T = tool_pose([0.5, 0.1, 0.8], [1.0, 0.0, 0.3])
    R = T[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
    assert np.allclose(R[:, 2], [1, 0, 0])  # approach, horizontal
    assert np.allclose(R[:, 1], [0, 0, -1])  # tool y down
    assert np.allclose(T[:3, 3], [0.5, 0.1, 0.8])


def fruit(i, c, r=0.03):
    return Fruit(id=i, center_base_m=np.array(c, float), radius_m=r, label="ripe", label_probs={"ripe": 1.0})


def test_plan_pregrasp_is_standoff_before_the_centre_and_checks_reach():
    planner = GraspPlanner(GraspConfig(standoff_m=0.1))
    f = fruit(0, [0.55, 0.0, 0.6])
    plan = planner.plan(f, 0.9, [f])
    assert plan.pick and plan.reachable
    assert np.allclose(plan.approach_dir_base, [1, 0, 0])
    assert np.allclose(plan.T_base_pregrasp[:3, 3], [0.55 - 0.13, 0, 0.6])
    far = fruit(1, [2.0, 0.0, 0.6])
    assert planner.plan(far, 0.9, [far]).reachable is False


def test_blocked_radial_approach_picks_a_clear_viewpoint():
    planner = GraspPlanner()
    target = fruit(0, [0.55, 0.0, 0.6])
    blocker = fruit(1, [0.45, 0.0, 0.6])  # 10 cm in front, on the radial line
    views = {"left": np.array([0.5, 0.4, 0.6]), "right": np.array([0.5, -0.4, 0.6])}
    cands = planner.candidates(target, [target, blocker], views)
    radial = [c for c in cands if c.viewpoint is None][0]
    assert radial.clearance_m < 0
    best = planner.best(target, [target, blocker], views)
    assert best.viewpoint is not None and best.clearance_m > 0 > radial.clearance_m
    assert abs(best.approach @ radial.approach) < 0.95  # turned away from the blocked line


def test_neighbour_straight_above_the_pads_does_not_block():
    planner = GraspPlanner()
    target = fruit(0, [0.55, 0.0, 0.6])
    above = fruit(1, [0.55, 0.0, 0.6 + 0.03 + 0.03 + 0.002])  # touching from above
    g = [c for c in planner.candidates(target, [target, above]) if c.viewpoint is None][0]
    assert g.clearance_m > 0
    beside = fruit(2, [0.55, 0.062, 0.6])  # touching from the side: in the way of a pad
    g = [c for c in planner.candidates(target, [target, beside]) if c.viewpoint is None][0]
    assert g.clearance_m < 0


def test_neighbour_behind_the_centre_plane_does_not_block():
    planner = GraspPlanner()
    target = fruit(0, [0.55, 0.0, 0.6])
    behind = fruit(1, [0.61, 0.0, 0.6])  # touching, on the far side
    g = [c for c in planner.candidates(target, [target, behind]) if c.viewpoint is None][0]
    assert g.clearance_m > 0


def test_a_truss_open_only_from_below_is_approached_steeply_from_below():
    """Neighbours in front of the fruit (towards the arm) and above them block every level approach
    and the old +-30 degree tilts; the cone's steeper approach from below is clear."""
    c = np.array([0.55, 0.0, 0.6])
    target = fruit(0, c)
    blockers = []
    for k, (az, dz) in enumerate([(0, 0.0), (30, 0.0), (-30, 0.0), (0, 0.05)]):
        a = math.radians(180 + az)  # the arm's shoulder is at the origin: azimuth 180 = straight in front
        blockers.append(fruit(k + 1, c + np.array([0.075 * math.cos(a), 0.075 * math.sin(a), dz])))
    fruits = [target, *blockers]
    old = GraspPlanner(GraspConfig(extra_elevations_deg=(-30.0, 30.0))).best(target, fruits)
    assert old.clearance_m < 0
    planner = GraspPlanner()
    best = planner.best(target, fruits)
    assert best.clearance_m > 0, best.clearance_m
    assert math.degrees(math.asin(best.approach[2])) >= 40  # + = the tool moves up: it comes from below
    level = [g for g in planner.candidates(target, fruits) if abs(g.approach[2]) < 1e-9]
    assert level and all(g.clearance_m < 0 for g in level)


def test_a_small_neighbour_in_front_between_the_pads_blocks_the_pull():
    """A cherry-sized neighbour just in front of the target (toward the arm) and a little below lies
    between the open pads, clear of the palm: only the held target, pulled back, runs into it."""
    target = fruit(0, [0.55, 0.0, 0.6], r=0.015)
    front = fruit(1, [0.525, 0.0, 0.58], r=0.013)
    g = [c for c in GraspPlanner().candidates(target, [target, front]) if c.viewpoint is None][0]
    old = [c for c in GraspPlanner(GraspConfig(carry_target=False)).candidates(target, [target, front]) if c.viewpoint is None][0]
    assert old.clearance_m > 0 > g.clearance_m
    # touching it at rest, beside or behind, is not in the way of the pull
    beside = fruit(2, [0.55, 0.0, 0.6 - 0.015 - 0.013 - 0.001], r=0.013)
    g = [c for c in GraspPlanner().candidates(target, [target, beside]) if c.viewpoint is None][0]
    assert g.clearance_m > 0


def test_a_truss_closed_on_one_side_of_the_front_is_approached_from_the_open_side():
    """Neighbours over one half of the fruit's front (0 to 40 degrees off the arm's line, level,
    above and below) block every approach turned up to 40 degrees, level or tilted; turned 80
    degrees to the open side, level, the gripper comes in clear."""
    c = np.array([0.55, 0.0, 0.6])
    target = fruit(0, c)
    blockers = []
    for az in range(-40, 1, 10):
        for el in (-60, -30, 0, 30):
            a, e = math.radians(180 + az), math.radians(el)  # azimuth 180 = straight in front, toward the shoulder
            d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
            blockers.append(fruit(len(blockers) + 1, c + 0.09 * d, r=0.012))
    fruits = [target, *blockers]
    old = GraspPlanner(GraspConfig(extra_azimuths_deg=(-40.0, -20.0, 20.0, 40.0))).best(target, fruits)
    assert old.clearance_m < 0
    best = GraspPlanner().best(target, fruits)
    assert best.clearance_m > 0.01, best.clearance_m
    assert best.viewpoint == "radial+80" and abs(best.approach[2]) < 1e-9
    radial = c / np.linalg.norm(c[:2])
    assert math.isclose(math.degrees(math.acos(float(best.approach[:2] @ radial[:2]))), 80.0, abs_tol=1e-6)
    assert best.approach[1] > 0  # it moves toward +y: it comes in from y < 0, the open side (the neighbours sit at y > 0)
