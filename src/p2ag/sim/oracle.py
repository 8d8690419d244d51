"""The simulator's ground truth, for evaluation only: the true fruit still on the plant, their
reach and clearance, which true fruit a map fruit or a plan stands for, and what an attempt
really did. Evaluation (:mod:`p2ag.evaluation.harvest`) and pick-model training
(:mod:`p2ag.sim.survey`) use it; the harvest loop never does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from p2ag.decision.grasp import GraspPlanner
from p2ag.harvest.observe import Look
from p2ag.sim.physics import PickPhysics
from p2ag.sim.robot import SimRobot
from p2ag.types import Fruit

VISIBLE_MIN_PX = 40  # a true fruit counts as seen in a view with at least this many pixels


def gt_radius(radii_m: np.ndarray) -> float:
    """Radius of the sphere standing in for a (slightly flattened) ellipsoid: the mean semi-axis."""
    return float(np.mean(np.asarray(radii_m, float)))


@dataclass
class GTFruit:
    id: int
    cls: str
    center: np.ndarray
    radius: float
    reachable: bool
    clearance_m: float
    graspable: bool  # fits the gripper's opening range

    @property
    def ripe_reachable(self) -> bool:
        return self.cls == "ripe" and self.reachable and self.graspable

    @property
    def pickable(self) -> bool:
        """The pick model's label: ripe, within reach and not blocked for the gripper."""
        return self.ripe_reachable and self.clearance_m >= 0.0

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "cls": self.cls, "center": [round(float(x), 4) for x in self.center], "radius": round(self.radius, 4),
                "reachable": self.reachable, "clearance_m": round(self.clearance_m, 4), "graspable": self.graspable,
                "pickable": self.pickable}


def ground_truth(robot: SimRobot, planner: GraspPlanner, view_positions: dict[str, np.ndarray],
                 check_ik: bool = True) -> list[GTFruit]:
    """The true state of every fruit still on the plant, with the planner's reach and
    clearance evaluated on the true geometry: IK for the best true approach and, for a ripe fruit
    the gripper can hold whose best approach the arm cannot reach, for the others in turn (as the
    loop does); the clearance is that of the approach that was reached."""
    hw = robot.hw
    live = [f for f in hw.world.plant.fruits if f.id not in hw.removed and hw.attached(f.id)]
    as_fruits = [Fruit(id=f.id, center_base_m=hw.fruit_center(f.id), radius_m=gt_radius(f.radii_m), label=f.cls, label_probs={})
                 for f in live]
    out = []
    for f, ff in zip(live, as_fruits):
        ranked = planner.ranked(ff, as_fruits, view_positions)
        g = ranked[0] if ranked else None
        reach = g is not None and g.reachable
        r_open = 0.057  # inner faces of the open pads
        graspable = 0.0125 <= float(min(f.radii_m[:2])) and float(max(f.radii_m)) < r_open - 0.004
        if reach and check_ik:
            reach = robot.can_reach([g.T_base_pregrasp, g.T_base_grasp])
            if not reach and f.cls == "ripe" and graspable:
                # the loop tries the other approach directions when the arm refuses one: so does the truth
                for alt in ranked[1:]:
                    if alt.reachable and robot.can_reach([alt.T_base_pregrasp, alt.T_base_grasp]):
                        g, reach = alt, True
                        break
        out.append(GTFruit(f.id, f.cls, ff.center_base_m, ff.radius_m, bool(reach),
                           float(g.clearance_m) if g is not None else -1.0, graspable))
    return out


def nearest_gt_id(point: np.ndarray | None, gt: Sequence[GTFruit]) -> int | None:
    """Id of the true fruit whose centre is nearest to ``point``, if within its radius + 1 cm."""
    if point is None:
        return None
    best, bd = None, math.inf
    for g in gt:
        d = float(np.linalg.norm(np.asarray(point) - g.center))
        if d < g.radius + 0.01 and d < bd:
            best, bd = g.id, d
    return best


@dataclass
class MapMatch:
    pairs: list[tuple[int, int, float]]  # (map index, gt index, centre distance m)
    unmatched_map: list[int]
    unmatched_gt: list[int]


def match_to_gt(est_centers: Sequence[np.ndarray], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
                gate_abs_m: float = 0.01) -> MapMatch:
    """One-to-one (Hungarian) matching of map fruits to true fruits; a pair counts when the
    estimated centre lies within the true radius + ``gate_abs_m`` of the true centre."""
    E = np.asarray(est_centers, float).reshape(-1, 3)
    G = np.asarray(gt_centers, float).reshape(-1, 3)
    if len(E) == 0 or len(G) == 0:
        return MapMatch([], list(range(len(E))), list(range(len(G))))
    D = np.linalg.norm(E[:, None, :] - G[None, :, :], axis=2)
    gate = np.asarray(gt_radii, float)[None, :] + gate_abs_m
    cost = np.where(D < gate, D, 1e6)
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(i), int(j), float(D[i, j])) for i, j in zip(rows, cols) if cost[i, j] < 1e6]
    mi = {p[0] for p in pairs}
    gi = {p[1] for p in pairs}
    return MapMatch(pairs, [i for i in range(len(E)) if i not in mi], [j for j in range(len(G)) if j not in gi])


def visible_ids(robot: SimRobot, look: Look, min_px: int = VISIBLE_MIN_PX) -> set[int]:
    """True ids of the fruit seen (at least ``min_px`` pixels) in some view of ``look``."""
    seen: set[int] = set()
    for c in look.captures:
        ids, cnt = np.unique(robot.render_of(c.frame).instance_ids, return_counts=True)
        seen |= {int(i) for i, n in zip(ids, cnt) if i != 0 and n >= min_px}
    return seen


def detected_ids(robot: SimRobot, look: Look) -> set[int]:
    """True ids of the fruit that some view's segmentation found: a predicted mask whose pixels
    lie mostly (at least half) on that fruit."""
    found: set[int] = set()
    for c in look.captures:
        ids = robot.render_of(c.frame).instance_ids
        for m in c.instances.masks:
            vals = ids[m]
            if vals.size == 0:
                continue
            cnt = np.bincount(vals.astype(np.int64))
            best = int(np.argmax(cnt))
            if best != 0 and cnt[best] >= 0.5 * vals.size:
                found.add(best)
    return found


def score_pick(physics: PickPhysics | None, target_gt: int | None, refused_reason: str | None = None) -> dict[str, Any]:
    """The scored outcome of an attempt on true fruit ``target_gt``: a success when the target is
    between the fingers after the retreat and no other fruit came off."""
    if physics is None:  # the arm did not go
        return {"success": False, "target_gt": target_gt, "reason": refused_reason or "refused", "knocked_off": [],
                "detached": [], "target_in_tool_m": None, "fingers_m": None}
    came_off, held = physics.came_off, physics.held
    if target_gt is not None and target_gt in held:
        knocked = [fid for fid in came_off if fid != target_gt]
    else:
        knocked = list(came_off)
    ok = target_gt is not None and target_gt in held and not knocked
    if ok:
        reason = "picked"
    elif target_gt is None:
        reason = "target is not a real fruit"
    elif target_gt in held:
        reason = f"picked, but knocked off {knocked}"
    elif target_gt in came_off:
        reason = "detached but dropped"
    else:
        reason = "fruit not detached" if not knocked else f"missed; knocked off {knocked}"
    detached = [{**d, "target": d["fruit"] == target_gt} for d in physics.detached]
    return {"success": ok, "target_gt": target_gt, "reason": reason, "knocked_off": knocked, "detached": detached,
            "target_in_tool_m": physics.in_tool_m.get(target_gt) if target_gt is not None else None,
            "fingers_m": physics.fingers_m if target_gt is not None else None}
