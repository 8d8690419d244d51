"""Harvest trials in simulation, scored against the simulator's ground truth.

:func:`run_trial` harvests one simulated plant: a :class:`~p2ag.sim.robot.SimRobot` driven by the
robot-agnostic :class:`~p2ag.harvest.loop.HarvestLoop`, with a :class:`TrialScorer` listening to the
loop and scoring each cycle with the oracle (:mod:`p2ag.sim.oracle`). :func:`evaluate_harvest`
(``p2ag eval harvest``) runs trials over many plants and aggregates map, pick-model and harvest
metrics; :func:`run_bench` (``p2ag bench``) times the perception cycle on saved frames.
"""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import PickModel, binary_metrics, decide, default_pick_model, resolve_pick_model
from p2ag.errors import InputError
from p2ag.harvest.confirm import ConfirmingLook
from p2ag.harvest.loop import HarvestLoop, LoopListener
from p2ag.harvest.observe import Look, observe_views
from p2ag.harvest.policy import Choice, DirectPolicy, MapPolicy
from p2ag.harvest.records import CycleRecord
from p2ag.harvest.replay import ReplayRobot
from p2ag.harvest.viewpoints import make_viewpoint_source
from p2ag.evaluation.visibility import add_planning, first_look_record, visibility_blocks
from p2ag.io.atomic import write_json
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.pipeline import Pipeline, load_classifier
from p2ag.sim.oracle import (GTFruit, MapMatch, detected_ids, ground_truth, match_to_gt, nearest_gt_id, score_pick,
                             visible_ids)
from p2ag.sim.plant import generate_plant
from p2ag.sim.robot import HarvestConfig, SimRobot, make_perception, perception_description, sim_pipeline
from p2ag.sim.scene import SimWorld
from p2ag.types import Fruit

#: Why a ripe reachable fruit was not picked, in the order of the pipeline (``harvest.losses``).
LOSS_REASONS = ("not_detected", "not_mapped", "labelled_not_ripe", "below_ripeness_gate", "too_little_support",
                "not_graspable", "rejected_by_pick_model", "no_clear_approach", "unreachable_plan",
                "dropped_at_confirming_look", "grasp_failed", "knocked_off", "loop_ended")


def percentile(values: Sequence[float], q: float) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def rate(num: float, den: float) -> float | None:
    return float(num / den) if den else None


def map_metrics(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant map records ``{"n_map", "n_gt", "n_matched", "pos_err_m": [...],
    "radius_err_m": [...], "label_ok": [...]}`` into precision/recall/errors."""
    n_map = sum(r["n_map"] for r in records)
    n_gt = sum(r["n_gt"] for r in records)
    n_vis = sum(r.get("n_gt_visible", r["n_gt"]) for r in records)
    n_m = sum(r["n_matched"] for r in records)
    pos = [e for r in records for e in r["pos_err_m"]]
    rad = [e for r in records for e in r["radius_err_m"]]
    lab = [x for r in records for x in r["label_ok"]]
    return {
        "precision": rate(n_m, n_map),
        "recall": rate(n_m, n_gt),
        "recall_visible": rate(sum(r.get("n_matched_visible", r["n_matched"]) for r in records), n_vis),
        "position_error_mm_median": None if not pos else round(1000 * percentile(pos, 50), 2),
        "position_error_mm_p90": None if not pos else round(1000 * percentile(pos, 90), 2),
        "radius_error_mm_median": None if not rad else round(1000 * percentile(rad, 50), 2),
        "label_accuracy": rate(sum(lab), len(lab)),
        "n_map": n_map, "n_gt": n_gt, "n_gt_visible": n_vis, "n_matched": n_m,
    }


def map_record(fruits: Sequence[Fruit], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
               gt_labels: Sequence[str], gt_visible: Sequence[bool] | None = None) -> tuple[dict[str, Any], MapMatch]:
    m = match_to_gt([f.center_base_m for f in fruits], gt_centers, gt_radii)
    vis = list(gt_visible) if gt_visible is not None else [True] * len(gt_centers)
    rec = {
        "n_map": len(fruits), "n_gt": len(gt_centers), "n_gt_visible": int(sum(vis)), "n_matched": len(m.pairs),
        "n_matched_visible": int(sum(vis[j] for _, j, _ in m.pairs)),
        "pos_err_m": [d for _, _, d in m.pairs],
        "radius_err_m": [abs(fruits[i].radius_m - gt_radii[j]) for i, j, _ in m.pairs],
        "label_ok": [fruits[i].label == gt_labels[j] for i, j, _ in m.pairs],
    }
    return rec, m


def harvest_summary(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant harvest trials ``{"attempts", "successes", "wrong_picks", "ripe_left",
    "ripe_reachable", "knocked_off"}``.

    ``success_rate`` is the share of the ripe reachable fruit (at the start) that were picked
    successfully (the issue's target); ``successes`` counts every successful pick, including ripe
    fruit the ground truth had not counted as reachable or graspable (those attempts are also
    ``wrong_picks``); ``success_per_attempt`` is successes per attempt.
    """
    att = sum(t["attempts"] for t in trials)
    suc = sum(t["successes"] for t in trials)
    rr = sum(t["ripe_reachable"] for t in trials)
    prr = sum(t.get("picked_ripe_reachable", 0) for t in trials)
    pickable0 = sum(t.get("pickable_at_start", 0) for t in trials)
    return {
        "pickable_at_start": pickable0,
        "attempts": att,
        "successes": suc,
        "picked_ripe_reachable": prr,
        "success_rate": rate(prr, rr),
        "success_per_attempt": rate(suc, att),
        "wrong_picks": sum(t["wrong_picks"] for t in trials),
        "knocked_off": sum(t.get("knocked_off", 0) for t in trials),
        "ripe_left": sum(t["ripe_left"] for t in trials),
        "losses": {k: sum(t.get("losses", {}).get(k, 0) for t in trials) for k in LOSS_REASONS},
        "wrong_pick_kinds": _sum_counts(t.get("wrong_pick_kinds", {}) for t in trials),
    }


def _sum_counts(dicts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for d in dicts:
        for k, v in d.items():
            out[k] = out.get(k, 0) + int(v)
    return dict(sorted(out.items()))


def _median(values: Sequence[float]) -> float | None:
    return percentile(values, 50)


# ----------------------------------------------------------------------------- one trial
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

    def to_json(self, with_pick_rows: bool = True) -> dict[str, Any]:
        out = {"plant_seed": self.plant_seed, "mode": self.mode, "n_fruits": len(self.gt),
               "ripe_reachable": len(self.ripe_reachable_ids), "pickable_at_start": sum(g.pickable for g in self.gt),
               "ripe_reachable_ids": self.ripe_reachable_ids, "gt": [g.to_json() for g in self.gt],
               "cycles": [c.to_json() for c in self.cycles], "attempts": self.attempts, "successes": self.successes,
               "picked_ripe_reachable": self.picked_ripe_reachable, "wrong_picks": self.wrong_picks,
               "knocked_off": len(self.knocked_off_ids), "knocked_off_ids": list(self.knocked_off_ids),
               "ripe_left": self.ripe_left, "map": self.map,
               "losses": {k: sum(v == k for v in self.loss_by_fruit.values()) for k in LOSS_REASONS},
               "loss_by_fruit": {str(k): v for k, v in sorted(self.loss_by_fruit.items())},
               "wrong_pick_kinds": {k: self.wrong_pick_kinds.count(k) for k in sorted(set(self.wrong_pick_kinds))},
               "first_look": self.first_look, "planning": self.planning}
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
        confirm = ConfirmingLook(perceive, min_p_ripe=model.gate.min_view_p_ripe) if mode == "map" and cfg.confirm else None
        source: Any = vps
        if mode == "map":
            source = make_viewpoint_source(cfg.viewpoints, world.plant.centroid_base_m, robot, radius=cfg.view_radius_m,
                                           max_views=cfg.max_views, seed=plant_seed)
        loop = HarvestLoop(robot, perceive, policy, source, max_cycles=cfg.max_cycles,
                           seed=int(np.random.SeedSequence([int(plant_seed), 0x3A9]).generate_state(1)[0]), listener=scorer,
                           confirm=confirm)
        run = loop.run()
        trial.loss_by_fruit = scorer.losses(run.ended)
        rr = set(trial.ripe_reachable_ids)
        trial.ripe_left = sum(g.id in rr for g in ground_truth(robot, planner, view_positions, check_ik=False))
        return trial
    finally:
        if own_world:
            world.close()


# ----------------------------------------------------------------------------- many trials
def evaluate_harvest(plants: int, seed: int, depth_mode: str = "ideal", perception: str = "pipeline",
                     pick_model: str | PickModel | None = None, baseline: bool = True,
                     progress: Any | None = None, classifier: Path | None = None,
                     threshold: float | None = None, foliage: str = "normal", viewpoints: str = "quarter-sphere",
                     max_views: int | None = None) -> dict[str, Any]:
    """``p2ag eval harvest``: harvest ``plants`` simulated plants (seeds ``seed`` ..) with the map
    and, unless ``baseline`` is False, with the direct baseline; the report of the issue."""
    model = pick_model if isinstance(pick_model, PickModel) else resolve_pick_model(pick_model)
    pipe = sim_pipeline(classifier=classifier) if perception == "pipeline" else None
    cfg = HarvestConfig(depth_mode=depth_mode, threshold=threshold, foliage=foliage, viewpoints=viewpoints, max_views=max_views)
    t0 = time.perf_counter()
    trials, base_trials = [], []
    for k in range(plants):
        s = seed + k
        trials.append(run_trial(s, model, perception, cfg, mode="map", pipeline=pipe).to_json())
        if baseline:
            base_trials.append(run_trial(s, model, perception, cfg, mode="direct", pipeline=pipe).to_json())
        if progress is not None:
            progress(k + 1)
    rows = [r for t in trials for r in t["pick_rows"]]
    y = [r["y"] for r in rows]
    thr = model.threshold if threshold is None else float(threshold)
    yp = [int(r["p"] >= thr) for r in rows]
    pm = binary_metrics(y, yp)
    cand = [(r["y"], int(r["p"] >= thr)) for r in rows if r["label"] == "ripe"]
    pc = binary_metrics([a for a, _ in cand], [b for _, b in cand])
    cycles = [c for t in trials for c in t["cycles"]]
    report: dict[str, Any] = {
        "plants": plants,
        "seed": seed,
        "depth": depth_mode,
        "foliage": foliage,
        "viewpoints": viewpoints,
        "max_views": max_views,
        "perception": perception_description(perception, pipe),
        "pick_model_name": model.name,
        "pick_threshold": thr,
        "fruits_gt": sum(t["n_fruits"] for t in trials),
        "ripe_reachable": sum(t["ripe_reachable"] for t in trials),
        "map": map_metrics([t["map"] for t in trials]),
        "pick_model": {"accuracy": pm["accuracy"], "precision": pm["precision"], "recall": pm["recall"], "n": pm["n"],
                       "positives": int(sum(y)),
                       "candidates": {"n": pc["n"], "accuracy": pc["accuracy"], "precision": pc["precision"], "recall": pc["recall"]}},
        "harvest": harvest_summary(trials),
        **visibility_blocks([t["first_look"] for t in trials], [t["planning"] for t in trials]),
        "cycle_s": {
            "perception_median": _median([c["perception_s"] + c["decision_s"] for c in cycles]),
            "total_median": _median([c["total_s"] for c in cycles]),
            "cycles": len(cycles),
        },
        "wall_s": round(time.perf_counter() - t0, 1),
        "per_plant": [{k: t[k] for k in ("plant_seed", "n_fruits", "ripe_reachable", "attempts", "successes", "picked_ripe_reachable",
                                         "wrong_picks", "knocked_off", "ripe_left", "losses")} for t in trials],
    }
    if baseline:
        report["baseline_direct"] = harvest_summary(base_trials)
        report["baseline_direct"]["per_plant"] = [{k: t[k] for k in ("plant_seed", "attempts", "successes", "picked_ripe_reachable", "wrong_picks", "knocked_off", "ripe_left", "losses")}
                                                  for t in base_trials]
    return report


def run_eval_harvest(out: Any, plants: int, seed: int, depth_mode: str, perception: str, pick_model: str = "default",
                     baseline: bool = True, classifier: Path | None = None, threshold: float | None = None,
                     foliage: str = "normal", viewpoints: str = "quarter-sphere", max_views: int | None = None) -> dict[str, Any]:
    """``p2ag eval harvest`` with a progress bar; writes the report atomically to ``out``."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    out = Path(out)
    if out.is_dir():
        raise InputError("--out must be a file name, not a folder", out)
    model = resolve_pick_model(pick_model)  # a bad file fails before any work
    if threshold is not None and not (0.0 <= threshold <= 1.0):
        raise InputError(f"--pick-threshold must be between 0 and 1, got {threshold}")
    if classifier is not None:
        load_classifier(Path(classifier))  # likewise a bad classifier file
    with Progress(TextColumn(f"harvesting ({depth_mode} depth)"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants)
        rep = evaluate_harvest(plants, seed, depth_mode, perception, pick_model=model, baseline=baseline,
                               progress=lambda k: prog.update(task, completed=k), classifier=classifier, threshold=threshold,
                               foliage=foliage, viewpoints=viewpoints, max_views=max_views)
    write_json(out, rep)
    return rep


def run_bench(out: Any, plants: int, repeats: int, seed: int, depth_mode: str, threads: int = 2,
              foliage: str = "normal") -> dict[str, Any]:
    """``p2ag bench``: render each plant's four views once, then time the per-view stages, the
    fusion and the decision on those saved frames (replayed through :func:`observe_views`; no
    rendering or physics in the numbers)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    cfg = HarvestConfig(depth_mode=depth_mode)
    pipe = sim_pipeline(threads)
    model = default_pick_model()
    confirmer = ConfirmingLook(pipe, min_p_ripe=model.gate.min_view_p_ripe)
    saved = []
    for k in range(plants):
        s = seed + k
        with SimWorld(generate_plant(s, foliage=foliage), scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
            frames = []
            for v in vps:
                robot.move_camera(v.T_base_cam)
                fr = robot.capture()
                fr.name = v.name
                frames.append(fr)
            # the close-up of the confirming look at the first decision's target, rendered once too
            vpos = {v.name: v.eye_base_m for v in vps}
            first = decide(observe_views(ReplayRobot(frames, robot.grasp_config), pipe, vps).semantic_map.fruits(), model,
                           GraspPlanner(robot.grasp_config), vpos)
            if first.plan.pick:
                robot.move_camera(confirmer.camera_pose(first.plan))
                fr = robot.capture()
                fr.name = "confirm"
                frames.append(fr)
            replay = ReplayRobot(frames, robot.grasp_config, source=f"plant {s}")
            saved.append((replay, vpos))
    planner = GraspPlanner(saved[0][0].grasp_config)
    stages: dict[str, list[float]] = {k: [] for k in ("segmentation", "classification", "measurement", "fusion", "decision",
                                                      "confirming_look")}
    cycles: list[float] = []
    cycles_confirm: list[float] = []
    n_obs = []
    with Progress(TextColumn("timing cycles"), BarColumn(), MofNCompleteColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants * repeats)
        for replay, vpos in saved:
            views = replay.viewpoints()[:4]
            for r in range(repeats + 1):  # the first round warms up and is not counted
                t0 = time.perf_counter()
                look = observe_views(replay, pipe, views)
                t1 = time.perf_counter()
                dec = decide(look.semantic_map.fruits(), model, planner, vpos)
                t2 = time.perf_counter()
                if dec.plan.pick and len(replay.frames) > 4:  # the close-up: perception and the checks (no rendering)
                    confirmer.check(replay, dec.plan)
                t3 = time.perf_counter()
                if r == 0:
                    continue
                stages["confirming_look"].append(t3 - t2)
                for k in ("segmentation", "classification", "measurement"):
                    stages[k].append(sum(c.timings_s.get(k, 0.0) for c in look.captures))
                stages["fusion"].append(sum(c.timings_s.get("fusion_add", 0.0) + c.timings_s.get("fusion", 0.0) for c in look.captures))
                stages["decision"].append(t2 - t1)
                cycles.append(t2 - t0)
                cycles_confirm.append(t3 - t0)
                n_obs.append(len(look.semantic_map.observations))
                prog.advance(task)
    rep = {
        "what": "median milliseconds per four-view cycle (4 frames: segmentation, classification, measurement summed over the views; fusion = map association + sphere fits; decision = pick model + grasp planning; confirming_look = the close-up's perception and checks, from the first target's pre-grasp pose), on saved simulated frames",
        "segmenter": type(pipe.segmenter).__name__,
        "classifier": type(pipe.classifier).__name__ if pipe.classifier is not None else "none",
        "pick_model": model.name, "depth": depth_mode, "foliage": foliage,
        "image_size": list(cfg.image_size), "plants": plants, "repeats": repeats, "threads": threads,
        "stage_ms_median": {k: round(1000 * float(np.median(v)), 2) for k, v in stages.items()},
        "cycle_ms_median": round(1000 * float(np.median(cycles)), 2),
        "cycle_ms_p90": round(1000 * float(np.percentile(cycles, 90)), 2),
        "cycle_with_confirming_look_ms_median": round(1000 * float(np.median(cycles_confirm)), 2),
        "cycle_with_confirming_look_ms_p90": round(1000 * float(np.percentile(cycles_confirm, 90)), 2),
        "observations_per_cycle_median": float(np.median(n_obs)),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_implementation()} {platform.python_version()}",
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
    }
    write_json(Path(out), rep)
    return rep
