"""Targeted looks: after a look, before the decision, the camera looks again at each fruit the map
is unsure of, from the reachable pose that sees it best.

On a crowded plant a fruit often shows in slivers between leaves. Every view then gives it a small
mask: an unsure ripeness, a radius too small, one view only. The pick gate
(:class:`~p2ag.decision.pick.PickGate`) rightly refuses such a fruit: ``below_ripeness_gate``,
``too_little_support``, ``not_graspable``. The answer is not a lower gate but a better view.

:class:`TargetedLook` chooses the fruit to look at again (:meth:`TargetedLook.wanted`): map fruit
within the arm's reach that are labelled ripe but stopped by the gate for one of ``reasons``, or
labelled otherwise with a fused ripe probability of at least ``min_p_ripe`` (a ripe fruit seen in
part may be called half-ripe), most probably ripe first, at most ``max_per_look`` a look. Every look
after a pick builds a fresh map, so a fruit a targeted look made pickable is looked at again in the
next look until it is picked; a place where a targeted look did not help (no clear pose, or the
fruit still unsure after it) is not looked at again after ``max_per_fruit`` such looks. For each it builds an
:class:`~p2ag.mapping.occupancy.OccupancyGrid` from the look's depth images and scores candidate
camera poses aimed at the fruit (spheres of ``radii`` around it, ``azimuths_deg`` /
``elevations_deg`` about the direction toward the robot) by the grid's line of sight to the fruit
(:meth:`~p2ag.mapping.occupancy.OccupancyGrid.line_of_sight`); the clearest one the arm reaches
(at least ``min_clear``) is taken. The view goes into the look's semantic map like any other: the
gate then judges the fruit on every view, the new one included, with its rules unchanged (a
sliver that saw the fruit green still counts: more evidence, never a lower bar).

The captures of targeted looks are kept apart from the look's own views
(``Look.inspections``), so that the views a source chose are counted as before.

A fruit seen in part also measures small: its mask is a part of its silhouette, and the sphere fit
of a small patch takes the small radius its width suggests. The gripper opens to the plan's radius,
and fingers opened too narrow close on the fruit's side and drop it (on dense tuning plants, every
"detached but dropped" attempt had a map radius 0.7 to 1.8 cm under the truth). No mask is larger
than the fruit's silhouette, so :func:`silhouette_radius` (the largest mask of the fruit's views,
as a disc at the fruit's distance) is a floor for its radius; with ``widen_to_silhouette`` the
harvest loop opens the fingers to it when it exceeds the plan's radius by more than 3 mm and the
corridor stays clear (:meth:`p2ag.harvest.loop.HarvestLoop.confirmed`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import PickGate
from p2ag.harvest.observe import Look, Perception, ViewCapture, capture_view
from p2ag.harvest.robot import Robot
from p2ag.harvest.viewpoints import candidate_viewpoints, within_reach_limits
from p2ag.jsontypes import JsonObject
from p2ag.mapping.occupancy import GridBox, OccupancyGrid
from p2ag.mapping.semantic_map import SemanticMap
from p2ag.mapping.viewpoints import Viewpoint
from p2ag.types import Fruit

#: Gate verdicts a better view can change (a fruit too big for the gripper seen clearly stays too big).
INSPECT_REASONS = ("below_ripeness_gate", "too_little_support", "not_graspable")


def silhouette_radius(fruit: Fruit, smap: SemanticMap) -> float | None:
    """The radius of the disc, at the fruit's distance, as large as the fruit's largest mask over
    its views in ``smap`` (``area = pi (f r / z)^2`` at the centre's depth ``z``); None when no view
    of it has a pose and camera. A floor for the radius: no mask is larger than the silhouette
    (a mask merged over two touching fruit would be: the loop checks the corridor for the wider opening)."""
    c = np.asarray(fruit.center_base_m, float)
    best = None
    for o in fruit.observations:
        view = smap.views.get(o.view)
        if view is None or view.T_base_cam is None or view.camera is None:
            continue
        T = np.asarray(view.T_base_cam, float)
        z = float((T[:3, :3].T @ (c - T[:3, 3]))[2])
        if z <= 0:
            continue
        f = 0.5 * (view.camera.fx + view.camera.fy)
        r = float(np.sqrt(max(float(o.area_px), 0.0) / np.pi) * z / f)
        best = r if best is None else max(best, r)
    if best is not None and fruit.outline_radius_m is not None:  # the outlines' size, when larger
        best = max(best, float(fruit.outline_radius_m))
    return best


@dataclass
class Inspection:
    """One targeted look: the fruit (map id and centre at the time), why, the pose and its line of sight."""

    fruit_id: int
    center_base_m: np.ndarray
    why: str
    view: str | None  # the pose's name; None when no reachable pose saw the fruit clearly enough
    clear: float | None = None  # the pose's line of sight to the fruit (0..1)
    reached: bool = False
    capture: ViewCapture | None = None
    planning_s: float = 0.0
    helped: bool = False  # after it, the fruit no longer needed a targeted look (the gate passes it)

    def to_json(self) -> JsonObject:
        return {"fruit_id": int(self.fruit_id), "center_base_m": [round(float(x), 4) for x in self.center_base_m],
                "why": self.why, "view": self.view, "clear": None if self.clear is None else round(float(self.clear), 3),
                "reached": self.reached, "helped": self.helped, "planning_s": round(self.planning_s, 4)}


@dataclass
class TargetedLook:
    """Look again at the fruit the map is unsure of (see the module doc)."""

    gate: PickGate
    planner: GraspPlanner
    reach: Callable[[np.ndarray], bool] | None = None  # camera pose -> the arm reaches it (IK); None: any
    radii: tuple[float, ...] = (0.25, 0.32)
    azimuths_deg: tuple[float, ...] = (-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0)
    elevations_deg: tuple[float, ...] = (-30.0, -15.0, 0.0, 15.0, 30.0)
    #: the elevations for a fruit labelled ripe whose shoulders no view saw (Fruit.surface_shoulders_seen False)
    #: when the gate asks for them (PickGate.require_shoulders_seen): from above, where they show
    shoulder_elevations_deg: tuple[float, ...] = (15.0, 30.0, 45.0)
    towards_robot: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    reasons: tuple[str, ...] = INSPECT_REASONS
    min_p_ripe: float = 0.25  # a fruit labelled other than ripe is looked at again from this fused p_ripe
    max_per_look: int = 3
    max_per_fruit: int = 1
    memory_radius_m: float = 0.025  # a fruit within this of a place looked at before is the same fruit
    min_clear: float = 0.3  # a pose that sees less of the fruit is not worth the move
    max_reach_checks: int = 8
    voxel_m: float = 0.02
    step_px: int = 8
    unknown_occupancy: float = 0.3
    confirm_margin: float = 0.3  # the confirming look moves to the clearest pose when it sees the target this much better
    widen_to_silhouette: bool = True  # the loop opens the fingers to silhouette_radius (see the module doc)
    futile: list[np.ndarray] = field(default_factory=list)  # centres where a targeted look did not help (this plant)

    def why(self, fruit: Fruit) -> str | None:
        """Why ``fruit`` deserves a targeted look (its gate verdict, or ``unsure_label``), or None."""
        if fruit.label == "ripe":
            reason = self.gate.reason(fruit)
            return reason if reason in self.reasons else None
        if float(fruit.label_probs.get("ripe", 0.0)) >= self.min_p_ripe:
            return "unsure_label"
        return None

    def wanted(self, fruits: Sequence[Fruit]) -> list[tuple[Fruit, str]]:
        """The fruit to look at again, most probably ripe first (see the module doc)."""
        out = []
        for f in fruits:
            why = self.why(f)
            if why is None or not self.planner.geometric_reach(np.asarray(f.center_base_m, float)):
                continue
            c = np.asarray(f.center_base_m, float)
            if sum(float(np.linalg.norm(c - q)) < self.memory_radius_m for q in self.futile) >= self.max_per_fruit:
                continue
            out.append((f, why))
        out.sort(key=lambda fw: -float(fw[0].label_probs.get("ripe", 0.0)))
        return out[: self.max_per_look]

    def candidates(self, center: np.ndarray, prefix: str, from_above: bool = False) -> list[Viewpoint]:
        return candidate_viewpoints(center, self.radii, self.azimuths_deg,
                                    self.shoulder_elevations_deg if from_above else self.elevations_deg,
                                    towards_robot=np.asarray(self.towards_robot, float), prefix=prefix)

    def needs_shoulders(self, fruit: Fruit) -> bool:
        """Whether ``fruit`` wants a look from above: labelled ripe, its shoulders seen by no view, and the gate
        asks for them."""
        return fruit.label == "ripe" and self.gate.wants_shoulders(fruit)

    def best_pose(self, grid: OccupancyGrid, center: np.ndarray, radius: float, prefix: str,
                  in_limits: Callable[[np.ndarray], bool] | None = None,
                  from_above: bool = False) -> tuple[Viewpoint | None, float | None]:
        """The reachable candidate pose with the clearest line of sight to the fruit at ``center``
        of ``radius`` (at least ``min_clear``), and that line of sight; ``(None, best seen)`` when there is none.
        ``from_above``: among the poses of ``shoulder_elevations_deg``."""
        c = np.asarray(center, float)
        cands = [v for v in self.candidates(c, prefix, from_above) if in_limits is None or in_limits(v.T_base_cam)]
        if not cands:
            return None, None
        clear = grid.line_of_sight(np.stack([v.eye_base_m for v in cands]), c, float(radius),
                                   unknown_occupancy=self.unknown_occupancy)
        order = np.argsort(-clear, kind="stable")
        for i in order[: self.max_reach_checks]:
            if clear[i] < self.min_clear:
                break
            if self.reach is None or self.reach(cands[int(i)].T_base_cam):
                return cands[int(i)], float(clear[i])
        return None, float(clear[order[0]])

    def grid(self, captures: Sequence[ViewCapture], centers: np.ndarray) -> OccupancyGrid:
        """An occupancy grid around ``centers`` (the fruit to look at) from the captures' depth."""
        P = np.asarray(centers, float).reshape(-1, 3)
        mid = 0.5 * (P.min(axis=0) + P.max(axis=0))
        half = 0.5 * (P.max(axis=0) - P.min(axis=0)) + max(self.radii) + 0.05
        g = OccupancyGrid(GridBox.around(mid, half, self.voxel_m), self.step_px)
        for cap in captures:
            self.integrate(g, cap)
        return g

    @staticmethod
    def integrate(grid: OccupancyGrid, cap: ViewCapture) -> None:
        if cap.frame.depth_m is not None and cap.frame.T_base_cam is not None:
            grid.integrate(cap.frame.depth_m, cap.frame.camera, cap.frame.T_base_cam)

    def limits(self, robot: Robot) -> Callable[[np.ndarray], bool]:
        """The arm's reach limits for a camera pose (cheap, before IK)."""
        limits = GraspPlanner(getattr(robot, "grasp_config", self.planner.config))
        return lambda T: within_reach_limits(robot, T, limits)

    @staticmethod
    def captures_of(look: Look) -> list[ViewCapture]:
        """Every capture of ``look``: the source's views, then its targeted looks' that were taken."""
        return look.captures + [i.capture for i in look.inspections if i.capture is not None]

    def look_grid(self, look: Look, center: np.ndarray) -> OccupancyGrid:
        """The occupancy grid around one fruit at ``center`` from all of ``look``'s depth images (the
        confirming look builds it once per target, for :meth:`clearer_pose` and a second close-up's
        :meth:`best_pose`)."""
        return self.grid(self.captures_of(look), np.asarray(center, float).reshape(1, 3))

    def clearer_pose(self, grid: OccupancyGrid, center: np.ndarray, radius: float, default: np.ndarray,
                     in_limits: Callable[[np.ndarray], bool] | None = None, margin: float | None = None) -> np.ndarray:
        """Where the confirming look should look from: ``default`` (its pose behind the pre-grasp
        pose), unless the reachable pose with the clearest line of sight to the target at ``center``
        sees it better through ``grid`` by at least ``margin`` (default ``confirm_margin``)."""
        margin = self.confirm_margin if margin is None else float(margin)
        own = float(grid.line_of_sight(np.asarray(default, float)[:3, 3].reshape(1, 3), center, radius,
                                       unknown_occupancy=self.unknown_occupancy)[0])
        if own >= 1.0 - margin:
            return default
        vp, clear = self.best_pose(grid, center, radius, "clear", in_limits)
        return vp.T_base_cam if vp is not None and clear is not None and clear >= own + margin else default

    def run(self, robot: Robot, perception: Perception, look: Look) -> list[Inspection]:
        """Look again at :meth:`wanted` of ``look``'s map; every new view goes into its semantic
        map, its capture into ``look.inspections``; the look's times grow by what they took."""
        todo = self.wanted(look.semantic_map.fruits())
        if not todo:
            return []
        t0 = time.perf_counter()
        grid = self.grid(self.captures_of(look), np.stack([np.asarray(f.center_base_m, float) for f, _ in todo]))
        planning = time.perf_counter() - t0
        in_limits = self.limits(robot)

        done: list[Inspection] = []
        for k, (f, why) in enumerate(todo):
            t1 = time.perf_counter()
            c = np.asarray(f.center_base_m, float)
            vp, clear = self.best_pose(grid, c, float(f.radius_m), f"insp{len(look.inspections)}", in_limits,
                                       from_above=self.needs_shoulders(f))
            ins = Inspection(int(f.id), c, why, None if vp is None else vp.name, clear,
                             planning_s=time.perf_counter() - t1 + (planning if k == 0 else 0.0))
            if vp is not None:
                cap, dc, dp = capture_view(robot, perception, vp, look.semantic_map)
                ins.capture, ins.reached = cap, cap.reached
                look.capture_s += dc
                look.perception_s += dp
                self.integrate(grid, cap)
            look.inspections.append(ins)
            done.append(ins)
        t2 = time.perf_counter()
        fruits = look.semantic_map.fruits()  # the final fusion, with the new views
        look.perception_s += time.perf_counter() - t2
        for ins in done:
            near = min(fruits, key=lambda f: float(np.linalg.norm(f.center_base_m - ins.center_base_m)), default=None)
            moved = near is None or float(np.linalg.norm(near.center_base_m - ins.center_base_m)) > 2 * self.memory_radius_m
            ins.helped = ins.view is not None and not moved and self.why(near) is None
            if not ins.helped:
                self.futile.append(ins.center_base_m.copy())
        return done
