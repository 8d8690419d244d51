"""What to pick after a look: the paper's map policy and the direct baseline.

A policy names the views it needs and turns a :class:`~p2ag.harvest.observe.Look` into a
:class:`Choice` (a :class:`~p2ag.types.HarvestPlan`, or "no pick"). Targets that failed twice
(:class:`FailureMemory`, the robot's own memory: where attempts failed) and targets the arm
refused in this cycle are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner, approach_angle, paper_grasp_center, tool_pose
from p2ag.decision.pick import Decision, PickModel, decide
from p2ag.harvest.observe import Look
from p2ag.mapping.viewpoints import QUARTER_SPHERE_NAMES
from p2ag.types import Fruit, HarvestPlan


@dataclass
class FailureMemory:
    """Where attempts failed (grasp centres, base frame); a target near two of them is given up."""

    radius_m: float = 0.025
    max_failures: int = 2
    failed_at: list[np.ndarray] = field(default_factory=list)

    def add(self, point: np.ndarray) -> None:
        self.failed_at.append(np.asarray(point, float).copy())

    def failures_near(self, point: np.ndarray) -> int:
        p = np.asarray(point, float)
        return sum(float(np.linalg.norm(p - q)) < self.radius_m for q in self.failed_at)

    def given_up(self, point: np.ndarray) -> bool:
        return self.failures_near(point) >= self.max_failures


@dataclass
class Choice:
    """A policy's answer: the plan, the map decision behind it (map policy), and the point the
    plan aims at (the target fruit's centre, or the grasp centre for the baseline)."""

    plan: HarvestPlan
    decision: Decision | None = None
    target_point_base_m: np.ndarray | None = None


class Policy(Protocol):
    name: str
    views: tuple[str, ...]

    def choose(self, look: Look, view_positions: Mapping[str, np.ndarray], memory: FailureMemory,
               refused: set[int]) -> Choice: ...


class MapPolicy:
    """The paper's decision: every fruit of the fused map scored by the pick model, the best one
    planned by the grasp planner (paper's approach formula), or "no pick"."""

    name = "map"
    views: tuple[str, ...] = QUARTER_SPHERE_NAMES

    def __init__(self, model: PickModel, planner: GraspPlanner, threshold: float | None = None,
                 views: Sequence[str] | None = None, min_clearance_m: float | None = 0.0):
        self.model = model
        self.planner = planner
        self.threshold = threshold
        self.min_clearance_m = min_clearance_m  # blocked fruit wait until their neighbours are picked
        if views is not None:
            self.views = tuple(views)

    def choose(self, look: Look, view_positions: Mapping[str, np.ndarray], memory: FailureMemory,
               refused: set[int]) -> Choice:
        fruits = look.semantic_map.fruits()
        exclude = {f.id for f in fruits if memory.given_up(f.center_base_m)} | set(refused)
        dec = decide(fruits, self.model, self.planner, view_positions, threshold=self.threshold, exclude=exclude,
                     min_clearance_m=self.min_clearance_m)
        target = _fruit(fruits, dec.plan.fruit_id)
        choice = Choice(dec.plan, dec, None if target is None else np.asarray(target.center_base_m, float))
        if target is not None and memory.failures_near(target.center_base_m) > 0:
            # a second attempt after a miss comes from another direction, when a clear one exists
            alts = self.alternatives(look, choice, view_positions)
            if alts:
                choice = Choice(alts[0], dec, choice.target_point_base_m)
        return choice

    def alternatives(self, look: Look, choice: Choice, view_positions: Mapping[str, np.ndarray]) -> list[HarvestPlan]:
        """Other approach directions to the same target, best first, that the planner finds
        reachable and not blocked (clearance at least that of the chosen one, or 0)."""
        fruits = look.semantic_map.fruits()
        target = _fruit(fruits, choice.plan.fruit_id)
        if target is None or choice.plan.approach_dir_base is None:
            return []
        chosen = np.asarray(choice.plan.approach_dir_base, float)
        cands = self.planner.ranked(target, fruits, view_positions)
        floor = min(0.0, max((g.clearance_m for g in cands if np.allclose(g.approach, chosen)), default=0.0))
        return [self.planner.plan(target, choice.plan.probability, fruits, view_positions, grasp=g,
                                  reason=f"{choice.plan.reason}; another approach")
                for g in cands if g.reachable and g.clearance_m >= floor and not np.allclose(g.approach, chosen, atol=1e-6)]


class DirectPolicy:
    """The baseline of a robot without a map: from the centre view only, the nearest observation
    labelled ripe, grasped by the paper's formula from its surface point and width, approached
    along the camera's horizontal viewing direction; until no ripe fruit is seen."""

    name = "direct"
    views: tuple[str, ...] = ("centre",)

    def __init__(self, planner: GraspPlanner):
        self.planner = planner

    def choose(self, look: Look, view_positions: Mapping[str, np.ndarray], memory: FailureMemory,
               refused: set[int]) -> Choice:
        cap = look.captures[0]
        cam_pos = np.asarray(cap.frame.T_base_cam)[:3, 3]
        ripe = [o for o in cap.observations if o.label == "ripe" and o.xyz_base_m is not None and o.depth_m is not None
                and o.id not in refused and not memory.given_up(np.asarray(o.xyz_base_m))]
        if not ripe:
            return Choice(HarvestPlan(None, 0.0, reason=f"no ripe fruit seen from the {cap.name}"))
        o = min(ripe, key=lambda o: float(o.depth_m))
        d = np.asarray(o.xyz_base_m, float) - cam_pos
        d[2] = 0
        d /= max(np.linalg.norm(d), 1e-9)
        w = float(o.width_m) if o.width_m is not None else 0.06
        center = paper_grasp_center(o.xyz_base_m, w, approach_angle(d))
        plan = HarvestPlan(fruit_id=int(o.id), probability=1.0, reason=f"nearest fruit labelled ripe ({cap.name} view)",
                           viewpoint=cap.name, grasp_center_base_m=center, approach_dir_base=d,
                           T_base_pregrasp=tool_pose(center - d * (self.planner.config.standoff_m + w / 2), d),
                           T_base_grasp=tool_pose(center, d), reachable=self.planner.geometric_reach(center),
                           target_radius_m=w / 2)
        return Choice(plan, None, center)


def _fruit(fruits: Sequence[Fruit], fruit_id: int | None) -> Fruit | None:
    return next((f for f in fruits if f.id == fruit_id), None) if fruit_id is not None else None
