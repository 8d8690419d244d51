"""The harvest loop: look, decide, pick, and again, until "no pick".

One cycle:

1. the camera visits the viewpoints a :class:`~p2ag.harvest.viewpoints.ViewpointSource` hands out
   one at a time (:func:`~p2ag.harvest.viewpoints.observe_source`: fixed views, or planned from
   what the views so far captured) and the semantic map fuses what the perception found;
2. the policy chooses a target and a grasp (or "no pick", which ends the plant);
3. the robot has the last word on reach: when the arm cannot reach a plan's pre-grasp or grasp
   pose, the policy's other approach directions to the same fruit are tried (up to
   ``max_alternatives``, best first: 16 since 2026-12-24, 4 before; the planner's reach check is
   geometric, the arm's IK is not), and when none is reachable the target is dropped and the policy
   decides again (up to ``max_refusals`` times);
2a. with a :class:`~p2ag.harvest.inspect.TargetedLook`, before the decision, the camera looks again
   at each fruit the map is unsure of (the gate stopped it, or its label is unsure) from the
   reachable pose with the clearest line of sight to it, and the map takes those views in;
4. with a :class:`~p2ag.harvest.confirm.ConfirmingLook`, the camera looks at the target from the
   pre-grasp pose first: the grasp is refined from that close-up, or the target is dropped (it
   counts as a failure there) and the policy decides again; with a targeted look, a blocked
   close-up is taken again from the clearest pose, and the fingers open to the target's silhouette
   radius when its masks show it larger than the plan's radius (:func:`~p2ag.harvest.inspect.silhouette_radius`);
5. the robot executes the plan and reports; where an attempt did not pick, the grasp centre is
   remembered: the next attempt on that fruit comes from another direction, and a target that
   failed twice is not tried again.

The loop never sees ground truth. An evaluation that has an oracle (the simulator) listens to
the loop through :class:`LoopListener` and scores what it did.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from p2ag.decision.pick import GRASP_RADIUS_RANGE_M
from p2ag.harvest.confirm import Confirmation, ConfirmingLook
from p2ag.harvest.inspect import TargetedLook, silhouette_radius
from p2ag.harvest.observe import Look, Perception
from p2ag.harvest.policy import Choice, FailureMemory, Policy
from p2ag.harvest.records import CycleRecord, PickReport
from p2ag.harvest.robot import Robot
from p2ag.harvest.viewpoints import FixedViewpoints, ViewpointSource, observe_source
from p2ag.mapping.semantic_map import MapConfig
from p2ag.mapping.viewpoints import Viewpoint
from p2ag.types import HarvestPlan


class LoopListener:
    """Hooks an evaluation (or a logger, a viewer) can override; each does nothing by default."""

    def on_cycle_start(self, cycle: int) -> None:
        """Before the look of ``cycle``."""

    def on_choice(self, cycle: int, look: Look, choice: Choice) -> None:
        """After the decision, before the robot executes it."""

    def on_cycle(self, record: CycleRecord, look: Look, choice: Choice) -> None:
        """After the cycle (``record.report`` is the robot's report, None for "no pick")."""


@dataclass
class CycleResult:
    """A cycle's record plus its look and choice (for pictures and evaluation)."""

    record: CycleRecord
    look: Look
    choice: Choice


@dataclass
class HarvestRun:
    """Every cycle of a run, and why it ended."""

    cycles: list[CycleRecord] = field(default_factory=list)
    ended: str = ""  # "no pick" or "cycle limit"

    @property
    def attempts(self) -> int:
        return sum(c.report is not None for c in self.cycles)

    @property
    def picked(self) -> int:
        return sum(c.report is not None and c.report.picked for c in self.cycles)


class HarvestLoop:
    """``HarvestLoop(robot, perception, policy, viewpoints)``: harvest one plant until "no pick".

    ``viewpoints``: where the camera looks from: a :class:`~p2ag.harvest.viewpoints.ViewpointSource`
    (fixed views or a next-best-view planner, :func:`~p2ag.harvest.viewpoints.make_viewpoint_source`),
    or a list of viewpoints (:func:`p2ag.mapping.viewpoints.quarter_sphere_viewpoints` around the plant,
    or the recorded views of a replay) among which the policy's ``views`` pick by name.
    """

    def __init__(self, robot: Robot, perception: Perception, policy: Policy, viewpoints: Sequence[Viewpoint] | ViewpointSource,
                 max_cycles: int = 12, max_refusals: int = 4, max_alternatives: int = 16, seed: int = 0,
                 listener: LoopListener | None = None, confirm: ConfirmingLook | None = None,
                 inspect: TargetedLook | None = None, map_config: MapConfig | None = None):
        if max_cycles < 1:
            raise ValueError("max_cycles must be at least 1")
        self.robot = robot
        self.perception = perception
        self.policy = policy
        if isinstance(viewpoints, ViewpointSource):
            self.source: ViewpointSource = viewpoints
            self.viewpoints = list(viewpoints.viewpoints)
        else:
            self.viewpoints = list(viewpoints)
            by_name = {v.name: v for v in self.viewpoints}
            missing = [n for n in policy.views if n not in by_name]
            if missing:
                raise ValueError(f"the policy needs views {missing} that are not among the viewpoints {sorted(by_name)}")
            self.source = FixedViewpoints([by_name[n] for n in policy.views], "fixed")
        self.looks = list(self.source.viewpoints)
        self.view_positions = {v.name: v.eye_base_m for v in self.viewpoints}
        self.max_cycles = int(max_cycles)
        self.max_refusals = int(max_refusals)
        self.max_alternatives = int(max_alternatives)
        self.map_config = map_config  # the looks' map settings (observe_source; the default's when None)
        self.rng = np.random.default_rng(seed)
        self.memory = FailureMemory()
        self.listener = listener or LoopListener()
        self.confirm = confirm
        self.inspect = inspect

    def look(self) -> Look:
        """The source's views, then (with ``inspect``) the targeted looks at the fruit the map is unsure of."""
        look = observe_source(self.robot, self.perception, self.source, seed=int(self.rng.integers(1 << 31)),
                              map_config=self.map_config)
        if self.inspect is not None:
            self.inspect.run(self.robot, self.perception, look)
        return look

    def decide(self, look: Look, exclude: set[int] | None = None) -> tuple[Choice, list[int]]:
        """The policy's choice after ``look`` (never one of ``exclude``), re-decided while the arm
        refuses the plan's poses; returns the choice and the targets the arm refused."""
        refused: set[int] = set(exclude or ())
        order: list[int] = []
        choice = self.policy.choose(look, self.view_positions, self.memory, refused)
        while choice.plan.pick and len(order) < self.max_refusals and not self.reachable(choice):
            other = self.other_approach(look, choice)
            if other is not None:
                return other, order
            refused.add(int(choice.plan.fruit_id))
            order.append(int(choice.plan.fruit_id))
            choice = self.policy.choose(look, self.view_positions, self.memory, refused)
        return choice, order

    def other_approach(self, look: Look, choice: Choice) -> Choice | None:
        """The first of the policy's other approach directions to the same target that the arm
        reaches (policies without ``alternatives`` have none)."""
        alternatives = getattr(self.policy, "alternatives", None)
        if alternatives is None:
            return None
        for plan in alternatives(look, choice, self.view_positions)[: self.max_alternatives]:
            alt = Choice(plan, choice.decision, choice.target_point_base_m)
            if self.reachable(alt):
                return alt
        return None

    def reachable(self, choice: Choice) -> bool:
        p = choice.plan
        return p.T_base_pregrasp is not None and p.T_base_grasp is not None and \
            bool(self.robot.can_reach([p.T_base_pregrasp, p.T_base_grasp]))

    def cycle(self, index: int) -> CycleResult:
        """One look, one decision and, when there is a plan, one attempt."""
        self.listener.on_cycle_start(index)
        t0 = time.perf_counter()
        look = self.look()
        t1 = time.perf_counter()
        choice, refused = self.decide(look)
        choice, dropped, confirmation = self.confirmed(look, choice, refused)
        t2 = time.perf_counter()
        self.listener.on_choice(index, look, choice)
        report: PickReport | None = None
        if choice.plan.pick:
            report = self.robot.execute(choice.plan)
            if not report.picked:
                self.memory.add(choice.plan.grasp_center_base_m)
        t3 = time.perf_counter()
        rec = CycleRecord(cycle=index, n_map=len(look.semantic_map.fruits()), plan=choice.plan, report=report,
                          perception_s=look.perception_s, decision_s=t2 - t1, capture_s=look.capture_s,
                          pick_s=t3 - t2, total_s=t3 - t0, refused=refused, dropped=dropped,
                          confirm=None if confirmation is None else confirmation.to_json(),
                          inspected=[i.to_json() for i in look.inspections],
                          crowded=[] if choice.decision is None else [c.to_json() for c in choice.decision.crowded.values()])
        self.listener.on_cycle(rec, look, choice)
        return CycleResult(rec, look, choice)

    def confirmed(self, look: Look, choice: Choice, refused: list[int]) -> tuple[Choice, list[dict], Confirmation | None]:
        """The choice after the confirming look (refined, or the next target after a drop); the
        dropped targets (``{"fruit_id", "center_base_m", "reason"}``) and the last confirmation."""
        dropped: list[dict] = []
        last: Confirmation | None = None
        fruits = {f.id: f for f in look.semantic_map.fruits()}
        in_limits = self.inspect.limits(self.robot) if self.inspect is not None else None
        while self.confirm is not None and choice.plan.pick and len(dropped) < self.max_refusals:
            pose, second = None, None
            if self.inspect is not None:  # one grid of the look around the target serves both poses
                inspect, c = self.inspect, np.asarray(choice.plan.grasp_center_base_m, float)
                grid = inspect.look_grid(look, c)
                if inspect.confirm_margin < 1.0:  # the clearest pose, when it sees much more
                    pose = inspect.clearer_pose(grid, c, float(choice.plan.target_radius_m or 0.03),
                                                self.confirm.camera_pose(choice.plan), in_limits)

                def second(center: np.ndarray, radius: float, grid=grid, inspect=inspect) -> np.ndarray | None:
                    """A blocked close-up is taken again from the clearest pose."""
                    vp = inspect.best_pose(grid, center, radius, "clear", in_limits)[0]
                    return None if vp is None else vp.T_base_cam
            last = self.confirm.check(self.robot, choice.plan, fruits.get(int(choice.plan.fruit_id)), second_pose=second,
                                      pose=pose)
            if last.ok and not self.still_clear(look, last.plan):
                last.ok = False
                last.reason = (f"the close-up shows it {100 * float(last.plan.target_radius_m or 0.0):.1f} cm in radius: "
                               "the map's other fruit are in the way of the wider fingers")
            if last.ok:
                last.plan = self.widened(look, last.plan)
                alt = Choice(last.plan, choice.decision, choice.target_point_base_m)
                return (alt if self.reachable(alt) else choice), dropped, last
            point = choice.target_point_base_m if choice.target_point_base_m is not None else choice.plan.grasp_center_base_m
            dropped.append({"fruit_id": int(choice.plan.fruit_id), "center_base_m": np.asarray(point, float).tolist(),
                            "reason": last.reason})
            self.memory.add(choice.plan.grasp_center_base_m)
            choice, more = self.decide(look, exclude={d["fruit_id"] for d in dropped} | set(refused))
            refused.extend(more)
        return choice, dropped, last

    def widened(self, look: Look, plan: HarvestPlan, min_change_m: float = 0.003) -> HarvestPlan:
        """``plan`` with the fingers opened to the target's silhouette radius
        (:func:`~p2ag.harvest.inspect.silhouette_radius`, at most the gripper's largest) when it is
        more than ``min_change_m`` larger than the plan's and the corridor stays clear; else ``plan``
        (only with a targeted look whose ``widen_to_silhouette`` is on)."""
        if self.inspect is None or not self.inspect.widen_to_silhouette or plan.target_radius_m is None:
            return plan
        target = next((f for f in look.semantic_map.fruits() if f.id == plan.fruit_id), None)
        r_sil = None if target is None else silhouette_radius(target, look.semantic_map)
        if r_sil is None or r_sil - float(plan.target_radius_m) <= min_change_m:
            return plan
        wide = replace(plan, target_radius_m=float(min(r_sil, GRASP_RADIUS_RANGE_M[1])))
        return wide if self.still_clear(look, wide) else plan

    def still_clear(self, look: Look, plan: HarvestPlan) -> bool:
        """Whether a plan refined by the confirming look keeps its corridor clear of the map's other
        fruit (checked again only when its radius changed; policies without a planner: True)."""
        planner = getattr(self.policy, "planner", None)
        target = next((f for f in look.semantic_map.fruits() if f.id == plan.fruit_id), None)
        if planner is None or target is None or plan.target_radius_m is None or \
                abs(float(plan.target_radius_m) - float(target.radius_m)) < 1e-9:
            return True
        others = [(f.center_base_m, f.radius_m) for f in look.semantic_map.fruits() if f.id != plan.fruit_id]
        return bool(planner.clearance(np.asarray(plan.grasp_center_base_m, float), np.asarray(plan.approach_dir_base, float),
                                      float(plan.target_radius_m), others) >= 0.0)

    def run(self) -> HarvestRun:
        run = HarvestRun()
        for k in range(self.max_cycles):
            res = self.cycle(k)
            run.cycles.append(res.record)
            if not res.record.plan.pick:
                run.ended = "no pick"
                break
        else:
            run.ended = "cycle limit"
        return run
