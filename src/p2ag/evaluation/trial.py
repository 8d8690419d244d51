"""One harvest trial in simulation, scored against the simulator's ground truth.

:func:`run_trial` harvests one simulated plant: a :class:`~p2ag.sim.robot.SimRobot` driven by the
robot-agnostic :class:`~p2ag.harvest.loop.HarvestLoop`, with a :class:`TrialScorer` listening to the
loop and scoring each cycle with the oracle (:mod:`p2ag.sim.oracle`) into a :class:`TrialRecord`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import PickModel
from p2ag.harvest.confirm import ConfirmingLook
from p2ag.harvest.inspect import TargetedLook
from p2ag.harvest.loop import HarvestLoop, LoopListener
from p2ag.harvest.observe import Look
from p2ag.harvest.policy import Choice, DirectPolicy, MapPolicy
from p2ag.harvest.records import CycleRecord
from p2ag.harvest.viewpoints import camera_reach, make_viewpoint_source
from p2ag.evaluation.harvest_metrics import LOSS_REASONS, map_record
from p2ag.evaluation.visibility import add_planning, first_look_record
from p2ag.mapping.semantic_map import MapConfig
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.pipeline import Pipeline
from p2ag.sim.oracle import (GTFruit, detected_ids, ground_truth, match_to_gt, nearest_gt_id, score_pick, visible_ids)
from p2ag.sim.plant import generate_plant
from p2ag.sim.config import HarvestConfig
from p2ag.sim.perception import make_perception
from p2ag.sim.robot import SimRobot
from p2ag.sim.scene import SimWorld


@dataclass


class TrialRecord:
    """One simulated plant harvested by the loop, scored by the oracle (keys: docs/FORMATS.md)."""

    plant_seed: int
    mode: str  # the policy: "map" or "direct"
    gt: list[GTFruit]  # the plant at the start
    cycles: list[CycleRecord] = field(default_factory=list)
    attempts: int = 0
    successes: int = 0
    picked_ripe_reachable: int = 0
    wrong_picks: int = 0
    knocked_off_ids: list[int] = field(default_factory=list)
    ripe_left: int = 0
    map: dict[str, Any] | None = None  # the first look's map against the truth
    pick_rows: list[dict[str, Any]] = field(default_factory=list)  # the first decision's rows, for pick-model metrics
    loss_by_fruit: dict[int, str] = field(default_factory=dict)  # ripe reachable fruit not picked -> why (LOSS_REASONS)
    wrong_pick_kinds: list[str] = field(default_factory=list)  # what each wrong pick's target really was (wrong_pick_kind)
    first_look: dict[str, Any] | None = None  # the first look's views and what they saw of the ripe reachable fruit
    planning: dict[str, float] = field(default_factory=dict)  # every look's view planning, summed (add_planning)

    @property
    def ripe_reachable_ids(self) -> list[int]:
        return [g.id for g in self.gt if g.ripe_reachable]

    @property
    def n_fruits(self) -> int:
        return len(self.gt)

    @property
    def ripe_reachable(self) -> int:
        return len(self.ripe_reachable_ids)

    @property
    def pickable_at_start(self) -> int:
        return sum(g.pickable for g in self.gt)

    @property
    def knocked_off(self) -> int:
        return len(self.knocked_off_ids)

    @property
    def losses(self) -> dict[str, int]:
        """How many ripe reachable fruit were lost to each reason (every reason of LOSS_REASONS)."""
        return {k: sum(v == k for v in self.loss_by_fruit.values()) for k in LOSS_REASONS}

    @property
    def wrong_pick_counts(self) -> dict[str, int]:
        """How many wrong picks of each kind (``wrong_pick_kinds`` of the JSON)."""
        return {k: self.wrong_pick_kinds.count(k) for k in sorted(set(self.wrong_pick_kinds))}

    def per_plant_json(self, keys: Sequence[str]) -> dict[str, Any]:
        """The counts named by ``keys`` (``per_plant`` of the report)."""
        return {k: getattr(self, k) for k in keys}

    def to_json(self, with_pick_rows: bool = True) -> dict[str, Any]:
        out = {"plant_seed": self.plant_seed, "mode": self.mode, "n_fruits": self.n_fruits,
               "ripe_reachable": self.ripe_reachable, "pickable_at_start": self.pickable_at_start,
               "ripe_reachable_ids": self.ripe_reachable_ids, "gt": [g.to_json() for g in self.gt],
               "cycles": [c.to_json() for c in self.cycles], "attempts": self.attempts, "successes": self.successes,
               "picked_ripe_reachable": self.picked_ripe_reachable, "wrong_picks": self.wrong_picks,
               "knocked_off": self.knocked_off, "knocked_off_ids": list(self.knocked_off_ids),
               "ripe_left": self.ripe_left, "map": self.map, "losses": self.losses,
               "loss_by_fruit": {str(k): v for k, v in sorted(self.loss_by_fruit.items())},
               "wrong_pick_kinds": self.wrong_pick_counts, "first_look": self.first_look, "planning": self.planning}
        if with_pick_rows:
            out["pick_rows"] = self.pick_rows
        return out


def wrong_pick_kind(g: GTFruit | None) -> str:
    """What the target of a wrong pick really was: ``no_fruit`` (the plan aimed at no true fruit),
    its class when not ripe (``half_ripe``, ``unripe``, ``rotten``), else ``ripe_out_of_reach`` or
    ``ripe_not_graspable``."""
    if g is None:
        return "no_fruit"
    if g.cls != "ripe":
        return g.cls
    return "ripe_not_graspable" if not g.graspable else "ripe_out_of_reach"


class TrialScorer(LoopListener):
    """Listens to the loop and scores it with the oracle: the truth at each cycle, the true
    fruit behind each target, what each attempt really did."""

    def __init__(self, robot: SimRobot, planner: GraspPlanner, view_positions: dict[str, np.ndarray], trial: TrialRecord,
                 on_cycle: Callable[[CycleRecord], None] | None = None,
                 on_look: Callable[[int, Look, Choice], None] | None = None):
        self.robot, self.planner, self.view_positions, self.trial = robot, planner, view_positions, trial
        self.gt: list[GTFruit] = trial.gt
        self.reach0 = {g.id: g.reachable for g in trial.gt}
        self.target_gt: int | None = None
        self._on_cycle, self._on_look = on_cycle, on_look
        self.attempted: set[int] = set()  # true ids that were the target of an attempt
        self.picked: set[int] = set()  # true ids picked successfully
        self.came_off: dict[int, str] = {}  # true id -> "grasp_failed" (its own attempt) | "knocked_off" (another's)
        self.dropped: set[int] = set()  # true ids the confirming look dropped
        self.last: tuple[Look, Choice, CycleRecord, list[GTFruit]] | None = None

    def on_cycle_start(self, cycle: int) -> None:
        if cycle == 0:
            self.gt = self.trial.gt
            return
        # the reach of the remaining fruit does not change: reuse the first IK answers
        self.gt = ground_truth(self.robot, self.planner, self.view_positions, check_ik=False)
        for g in self.gt:
            g.reachable = self.reach0.get(g.id, g.reachable)

    def on_choice(self, cycle: int, look: Look, choice: Choice) -> None:
        gt = self.gt
        add_planning(self.trial, look)
        self.target_gt = nearest_gt_id(choice.target_point_base_m, gt) if choice.plan.pick else None
        if self._on_look is not None:
            self._on_look(cycle, look, choice)
        if cycle != 0:
            return
        fruits = look.semantic_map.fruits()
        seen = visible_ids(self.robot, look)
        rec, match = map_record(fruits, [g.center for g in gt], [g.radius for g in gt], [g.cls for g in gt],
                                [g.id in seen for g in gt])
        self.trial.map = rec
        self.trial.first_look = first_look_record(self.robot, look, [g.id for g in gt if g.ripe_reachable], look.planned_views)
        dec = choice.decision
        if dec is not None:
            gt_by_idx = {i: gt[j] for i, j, _ in match.pairs}
            for i, f in enumerate(fruits):
                g = gt_by_idx.get(i)
                self.trial.pick_rows.append({"features": dec.features[f.id], "label": f.label, "y": int(g.pickable) if g else 0,
                                             "p": dec.probabilities[f.id], "gt_id": None if g is None else g.id})

    def on_cycle(self, record: CycleRecord, look: Look, choice: Choice) -> None:
        t = self.trial
        for d in record.dropped:
            gid = nearest_gt_id(np.asarray(d["center_base_m"], float), self.gt)
            if gid is not None:
                self.dropped.add(gid)
        if record.report is not None:
            target = self.target_gt
            physics = self.robot.last_pick if record.report.status != "refused" else None
            out = score_pick(physics, target, record.report.reason)
            out["wall_s"] = round(record.report.wall_s, 3)
            record.outcome = out
            t.attempts += 1
            t.successes += int(out["success"])
            t.picked_ripe_reachable += int(out["success"] and target in t.ripe_reachable_ids)
            gtd = {g.id: g for g in self.gt}
            if target is None or not gtd[target].ripe_reachable:
                t.wrong_picks += 1
                t.wrong_pick_kinds.append(wrong_pick_kind(gtd.get(target) if target is not None else None))
            t.knocked_off_ids.extend(out["knocked_off"])
            if target is not None:
                self.attempted.add(target)
                if out["success"]:
                    self.picked.add(target)
            if physics is not None:
                for fid in physics.came_off:
                    if fid not in self.picked:
                        self.came_off.setdefault(fid, "grasp_failed" if fid == target else "knocked_off")
        self.last = (look, choice, record, self.gt)
        t.cycles.append(record)
        if self._on_cycle is not None:
            self._on_cycle(record)


    def losses(self, ended: str) -> dict[int, str]:
        """For every ripe reachable fruit not picked, the first reason (:data:`LOSS_REASONS`).

        A fruit that came off is ``grasp_failed`` (its own attempt) or ``knocked_off`` (another
        fruit's); one still hanging after an attempt on it is ``grasp_failed``; after a cycle
        limit ``loop_ended``; otherwise the earliest stage of the last look that lost it: not in
        any view's segmentation, in no map fruit (for the baseline: no 3D point), labelled other
        than ripe, refused by the arm, no reachable and clear approach, or below the pick threshold.
        """
        out: dict[int, str] = {}
        left = [i for i in self.trial.ripe_reachable_ids if i not in self.picked]
        if not left:
            return out
        look, choice, record, gt = self.last
        detected = detected_ids(self.robot, look)
        fruits = look.semantic_map.fruits()
        on_plant = {g.id: g for g in gt}
        if choice.decision is not None:  # the map policy: which map fruit stands for each true one
            match = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
            by_gt = {gt[j].id: fruits[i] for i, j, _ in match.pairs}
        else:  # the baseline: the centre view's observations with a 3D point
            obs = [o for o in look.captures[0].observations if o.xyz_base_m is not None]
            match = match_to_gt([o.xyz_base_m for o in obs], [g.center for g in gt], [g.radius for g in gt])
            by_gt = {gt[j].id: obs[i] for i, j, _ in match.pairs}
        refused = set(record.refused)
        for fid in left:
            if fid in self.came_off:
                out[fid] = self.came_off[fid]
            elif fid in self.attempted:
                out[fid] = "grasp_failed"
            elif fid in self.dropped and fid in on_plant:
                out[fid] = "dropped_at_confirming_look"
            elif ended == "cycle limit" or fid not in on_plant:
                out[fid] = "loop_ended"
            elif fid not in detected:
                out[fid] = "not_detected"
            elif fid not in by_gt:
                out[fid] = "not_mapped"
            else:
                f = by_gt[fid]
                dec = choice.decision
                grasp = dec.grasps.get(f.id) if dec is not None else True
                if f.label != "ripe":
                    out[fid] = "labelled_not_ripe"
                elif dec is not None and f.id in dec.gated:
                    out[fid] = dec.gated[f.id]
                elif f.id in refused:
                    out[fid] = "unreachable_plan"
                elif dec is not None and (grasp is None or not grasp.reachable or f.id in dec.blocked):
                    out[fid] = "no_clear_approach"
                else:
                    out[fid] = "rejected_by_pick_model"
        return out


def run_trial(plant_seed: int, model: PickModel, perception: str = "gt", config: HarvestConfig | None = None,
              mode: str = "map", pipeline: Pipeline | None = None, world: SimWorld | None = None,
              on_cycle: Callable[[CycleRecord], None] | None = None,
              on_look: Callable[[int, Look, Choice], None] | None = None) -> TrialRecord:
    """Harvest one simulated plant until "no pick" (or the cycle limit) and score it.

    ``mode`` ``map``: the paper's policy (four views, map, pick model). ``direct``: the baseline
    (one look from the centre, nearest fruit labelled ripe).
    """
    cfg = config or HarvestConfig()
    own_world = world is None
    if world is None:
        world = SimWorld(generate_plant(plant_seed, foliage=cfg.foliage), scene_seed=cfg.scene_seed if cfg.scene_seed is not None else plant_seed)
    try:
        robot = SimRobot(world, cfg, seed=plant_seed)
        planner = GraspPlanner(robot.grasp_config)
        vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
        view_positions = {v.name: v.eye_base_m for v in vps}
        trial = TrialRecord(int(plant_seed), mode, ground_truth(robot, planner, view_positions))
        if mode == "map":
            policy: Any = MapPolicy(model, planner, threshold=cfg.threshold)
        elif mode == "direct":
            policy = DirectPolicy(planner)
        else:
            raise ValueError(f"mode must be 'map' or 'direct', got {mode!r}")
        scorer = TrialScorer(robot, planner, view_positions, trial, on_cycle=on_cycle, on_look=on_look)
        perceive = make_perception(perception, robot, pipeline)
        confirm = (ConfirmingLook(perceive, min_p_ripe=model.gate.min_view_p_ripe,
                                  min_refine_radius_share=cfg.confirm_min_refine_radius_share)
                   if mode == "map" and cfg.confirm else None)
        inspect = None
        if mode == "map" and cfg.targeted_looks:
            inspect = TargetedLook(model.gate, planner, reach=camera_reach(robot), max_per_look=cfg.targeted_max_per_look,
                                   max_per_fruit=cfg.targeted_max_per_fruit)
        source: Any = vps
        if mode == "map":
            source = make_viewpoint_source(cfg.viewpoints, world.plant.centroid_base_m, robot, radius=cfg.view_radius_m,
                                           max_views=cfg.max_views, seed=plant_seed)
        loop = HarvestLoop(robot, perceive, policy, source, max_cycles=cfg.max_cycles, max_alternatives=cfg.max_alternatives,
                           seed=int(np.random.SeedSequence([int(plant_seed), 0x3A9]).generate_state(1)[0]), listener=scorer,
                           confirm=confirm, inspect=inspect, map_config=MapConfig(radius_prior=cfg.map_radius_prior,
                                                                                        grip_fit=cfg.map_grip_fit,
                                                                                        grip_views_floor=cfg.map_grip_views_floor))
        run = loop.run()
        trial.loss_by_fruit = scorer.losses(run.ended)
        rr = set(trial.ripe_reachable_ids)
        trial.ripe_left = sum(g.id in rr for g in ground_truth(robot, planner, view_positions, check_ik=False))
        return trial
    finally:
        if own_world:
            world.close()

