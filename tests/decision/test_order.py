"""The order of the picks in a crowded truss (p2ag.decision.order): a ripe fruit in another's way
goes first; a fruit blocked by one that may not be picked is never pushed through."""

from __future__ import annotations

import numpy as np

from p2ag.decision.grasp import GraspConfig, GraspPlanner
from p2ag.decision.order import crowded_fruit, first_pick
from p2ag.decision.pick import PickModel, decide

from .test_pick import fruit

C = np.array([0.55, 0.0, 0.6])  # the arm's shoulder is near the origin: +x points away from it


def nearer_is_better() -> PickModel:
    """Over 0.5 for every ripe fruit, a little higher the nearer its reference view."""
    return PickModel("test", ["depth_m"], [-1.0], 5.0, [0.0], [1.0])


def radial_only() -> GraspPlanner:
    """A planner whose only approach is the radial one (no turned or tilted candidates)."""
    return GraspPlanner(GraspConfig(extra_azimuths_deg=(), extra_elevations_deg=()))


def test_the_ripe_fruit_in_the_only_approach_goes_first():
    target = fruit(1, C, depth=0.30)  # the more probable one
    blocker = fruit(2, C - [0.065, 0.0, 0.0], depth=0.45)  # in front of it, on its only approach line
    planner = radial_only()
    d = decide([target, blocker], nearer_is_better(), planner, min_clearance_m=0.0)
    assert d.grasps[1].clearance_m < 0 and 1 in d.blocked
    assert d.plan.pick and d.plan.fruit_id == 2
    assert d.crowded[1].blockers == (2,) and d.crowded[1].freeable
    assert "in the way of fruit 1" in d.plan.reason
    # picked: the next look's map no longer has it, and the freed fruit's only approach is clear
    after = decide([fruit(1, C, depth=0.30)], nearer_is_better(), planner, min_clearance_m=0.0)
    assert after.plan.pick and after.plan.fruit_id == 1 and after.grasps[1].clearance_m > 0.01


def test_a_blocker_that_is_not_ripe_leaves_the_fruit_blocked():
    target = fruit(1, C, depth=0.30)
    blocker = fruit(2, C - [0.065, 0.0, 0.0], "unripe", depth=0.45)
    d = decide([target, blocker], nearer_is_better(), radial_only(), min_clearance_m=0.0)
    assert not d.plan.pick and 1 in d.blocked and d.probabilities[1] == 0.0  # never pushed through
    assert d.crowded[1].blockers == (2,) and not d.crowded[1].freeable
    assert "blocked" in d.plan.reason


def test_a_crowded_fruit_waits_for_the_ripe_neighbour_in_its_corridor():
    """The target has a way in (under 1 cm of clearance, from below) and the higher probability; its
    neighbour in front and above has room to spare. The neighbour goes first: the target's corridor is then free."""
    target = fruit(1, C, depth=0.30)
    front = fruit(2, C + [-0.065, 0.0, 0.02], depth=0.45)
    planner = GraspPlanner()
    fruits = [target, front]
    d = decide(fruits, nearer_is_better(), planner, min_clearance_m=0.0)
    assert 0 < d.grasps[1].clearance_m < 0.01 < d.grasps[2].clearance_m
    assert d.probabilities[1] > d.probabilities[2] > 0.5
    assert d.plan.fruit_id == 2 and d.crowded[1].blockers == (2,)
    plain = decide(fruits, nearer_is_better(), planner, min_clearance_m=0.0, crowded_first=False)
    assert plain.plan.fruit_id == 1 and not plain.crowded  # the order the pick model alone gives


def test_a_fruit_not_over_the_threshold_never_goes_first_because_it_blocks():
    target = fruit(1, C, depth=0.30)
    front = fruit(2, C + [-0.065, 0.0, 0.02], depth=0.45)
    planner = GraspPlanner()
    d = decide([target, front], nearer_is_better(), planner, min_clearance_m=0.0)
    probs = dict(d.probabilities)
    probs[2] = 0.4  # below the threshold: not pickable, so the target is not freeable and goes as it is
    cands = {k: planner.ranked(f, [target, front]) for k, f in ((1, target), (2, front))}
    crowded = crowded_fruit([target, front], cands, planner, {1})
    assert not crowded[1].freeable
    assert first_pick([target, front], probs, 0.5, crowded).id == 1
    assert first_pick([target, front], {1: 0.3, 2: 0.4}, 0.5, crowded) is None
