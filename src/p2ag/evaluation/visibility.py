"""How well the views of a look saw each true fruit, from the renderer's masks (oracle only).

For every fruit and view: the share of its silhouette that is visible, the pixels of its id in
the render's instance mask over the pixels of its unoccluded silhouette (the projected disc of
the sphere standing in for the fruit, :func:`p2ag.sim.oracle.gt_radius`, clipped to the image).
A fruit counts as *seen* in a view with at least :data:`p2ag.sim.oracle.VISIBLE_MIN_PX` pixels.

:func:`visibility_summary` gives the ``visibility`` block of ``p2ag eval harvest``:
``views_histogram`` (share of the fruit seen in ``"0"``, ``"1"``, ``"2"``, ``"3+"`` of the views
taken) and ``mean_visible_fraction`` (the mean over fruit of the mean over the views taken).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from p2ag.harvest.observe import Look, ViewCapture
from p2ag.sim.oracle import VISIBLE_MIN_PX, detected_ids, gt_radius
from p2ag.sim.robot import SimRobot
from p2ag.types import CameraIntrinsics

HISTOGRAM_KEYS = ("0", "1", "2", "3+")


def silhouette_px(center_base_m: np.ndarray, radius_m: float, T_base_cam: np.ndarray, camera: CameraIntrinsics) -> int:
    """Pixels of the image inside the projected disc of a sphere (0 when behind the camera)."""
    T = np.asarray(T_base_cam, float)
    p = T[:3, :3].T @ (np.asarray(center_base_m, float) - T[:3, 3])
    d = float(np.linalg.norm(p))
    if p[2] <= radius_m or d <= radius_m:
        return 0
    u, v = camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy
    # the silhouette of a sphere is an ellipse; near the image centre a disc of this radius
    r_px = camera.fx * radius_m / math.sqrt(d * d - radius_m * radius_m) * (d / p[2])
    u0, u1 = max(0, int(math.floor(u - r_px))), min(camera.width - 1, int(math.ceil(u + r_px)))
    v0, v1 = max(0, int(math.floor(v - r_px))), min(camera.height - 1, int(math.ceil(v + r_px)))
    if u1 < u0 or v1 < v0:
        return 0
    uu, vv = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    return int(np.count_nonzero((uu - u) ** 2 + (vv - v) ** 2 <= r_px * r_px))


@dataclass
class FruitVisibility:
    """One true fruit over the views of a look."""

    id: int
    fractions: list[float]  # per view: visible share of its silhouette (0..1)
    pixels: list[int]  # per view: its visible pixels

    @property
    def views_seen(self) -> int:
        return sum(n >= VISIBLE_MIN_PX for n in self.pixels)

    @property
    def mean_fraction(self) -> float:
        return float(np.mean(self.fractions)) if self.fractions else 0.0


def look_visibility(robot: SimRobot, captures: Sequence[ViewCapture], fruit_ids: Sequence[int]) -> list[FruitVisibility]:
    """Per fruit of ``fruit_ids`` (true ids still on the plant), what each capture saw of it."""
    plant = robot.world.plant
    out = {int(i): FruitVisibility(int(i), [], []) for i in fruit_ids}
    for c in captures:
        ids = robot.render_of(c.frame).instance_ids
        counts = np.bincount(ids.ravel().astype(np.int64), minlength=max(out, default=0) + 1)
        for fid, fv in out.items():
            n = int(counts[fid]) if fid < len(counts) else 0
            full = silhouette_px(robot.hw.fruit_center(fid), gt_radius(plant.fruit(fid).radii_m), c.frame.T_base_cam, c.frame.camera)
            fv.pixels.append(n)
            fv.fractions.append(float(min(1.0, n / full)) if full > 0 else 0.0)
    return list(out.values())


def visibility_summary(fruits: Sequence[tuple[int, float]]) -> dict[str, Any]:
    """``{"views_histogram": {"0", "1", "2", "3+"}, "mean_visible_fraction", "n"}`` over fruit given
    as ``(views seen in, mean visible fraction)``."""
    n = len(fruits)
    hist = {k: 0 for k in HISTOGRAM_KEYS}
    for seen, _ in fruits:
        hist[HISTOGRAM_KEYS[min(int(seen), 3)]] += 1
    return {"views_histogram": {k: (round(v / n, 4) if n else None) for k, v in hist.items()},
            "mean_visible_fraction": round(float(np.mean([f for _, f in fruits])), 4) if n else None,
            "n": n}


def detection_summary(detected: int, total: int) -> dict[str, Any]:
    """``{"ripe_reachable_detected", "ripe_reachable", "rate"}``: fruit in at least one view's segmentation."""
    return {"ripe_reachable_detected": int(detected), "ripe_reachable": int(total), "rate": round(detected / total, 4) if total else None}


def first_look_record(robot: SimRobot, look: Look, ripe_reachable_ids: Sequence[int], planned_views: int = 0) -> dict[str, Any]:
    """A trial's first look: the views taken, the planning time, and per ripe reachable fruit the
    views it was seen in, its mean visible fraction and whether a view's segmentation found it;
    ``planned_views``: how many of the views a planner chose (after its initial ones)."""
    vis = look_visibility(robot, look.captures, ripe_reachable_ids)
    found = detected_ids(robot, look)
    return {"views": [c.name for c in look.captures], "planning_s": round(float(look.planning_s), 4),
            "planned_views": int(planned_views), "planning_cpu_s": round(float(look.planning_cpu_s), 4),
            "fruit": [{"id": v.id, "views_seen": v.views_seen, "visible_fraction": round(v.mean_fraction, 4),
                       "detected": v.id in found} for v in vis]}


def add_planning(trial: Any, look: Look) -> None:
    """Add a look's view planning (views, planned views, wall and CPU seconds) to ``trial.planning``."""
    p = trial.planning
    for k, v in (("looks", 1), ("views", len(look.captures)), ("planned_views", look.planned_views),
                 ("planning_s", look.planning_s), ("planning_cpu_s", look.planning_cpu_s)):
        p[k] = p.get(k, 0) + v


def visibility_blocks(records: Sequence[dict[str, Any] | None], planning: Sequence[dict[str, float]] = ()) -> dict[str, Any]:
    """The ``visibility``, ``detection`` and ``views`` blocks of ``p2ag eval harvest`` from the
    trials' :func:`first_look_record` (the first look of every plant, the fruit ripe and reachable then)."""
    recs = [r for r in records if r is not None]
    fruit = [f for r in recs for f in r["fruit"]]
    views = [len(r["views"]) for r in recs]
    planned = [r["planning_s"] / r["planned_views"] for r in recs if r.get("planned_views")]
    planned_cpu = [r["planning_cpu_s"] / r["planned_views"] for r in recs if r.get("planned_views")]
    return {"visibility": visibility_summary([(f["views_seen"], f["visible_fraction"]) for f in fruit]),
            "detection": detection_summary(sum(bool(f["detected"]) for f in fruit), len(fruit)),
            "views": {"per_look_mean": round(float(np.mean(views)), 2) if views else None,
                      "planning_s_per_planned_view_median": round(float(np.median(planned)), 4) if planned else None,
                      "planning_cpu_s_per_planned_view_median": round(float(np.median(planned_cpu)), 4) if planned_cpu else None,
                      **_all_looks(planning)}}


def _all_looks(planning: Sequence[dict[str, float]]) -> dict[str, Any]:
    """Planning over every look of every trial: seconds per planned view (wall, CPU) and views per look."""
    tot = {k: sum(p.get(k, 0) for p in planning) for k in ("looks", "views", "planned_views", "planning_s", "planning_cpu_s")}
    n = tot["planned_views"]
    return {"all_looks_views_per_look": round(tot["views"] / tot["looks"], 2) if tot["looks"] else None,
            "all_looks_planning_s_per_planned_view": round(tot["planning_s"] / n, 4) if n else None,
            "all_looks_planning_cpu_s_per_planned_view": round(tot["planning_cpu_s"] / n, 4) if n else None}
