"""The confirming look: before the arm commits to a grasp, the wrist camera looks at the target
from just behind the pre-grasp pose, as real harvesters servo on that view.

:class:`ConfirmingLook` moves the camera through the :class:`~p2ag.harvest.robot.Robot` protocol
(``move_camera`` then ``capture``: a simulated, replayed or real robot gets the same look), runs
the per-view perception on the close-up, places what it sees with the map's own rules
(:class:`~p2ag.mapping.semantic_map.SemanticMap`, one view) and checks the target:

- a fruit is there: one placed within ``max_offset_m`` (plus the fruit's radius) of the map's centre;
- it is still ripe: a ripe probability of at least the pick gate's per-view minimum, the same rule
  as for every view of the map (a close-up from above sees the shoulders, the last part to colour,
  and may call a ripe fruit half-ripe: on tuning plants 200..259 the close-up's own label dropped
  ripe fruit and never a half-ripe one);

then refines the grasp centre to the close-up's estimate (the nearer view measures depth better),
keeping the approach direction (not when the close-up's fruit measures under
``min_refine_radius_share`` of the plan's radius: a leaf hides the rest of it, and the centre of the
part it shows lies toward that part: on dense tuning plant 2224 such a shift of 1.5 cm, for a close-up
radius 1.45 cm against the map's 3.2 cm, put the fingers off a fruit that then slipped out), and takes
the close-up's radius when it is larger than the map's by
more than ``min_radius_change_m`` (the gripper opens to fit it: a stereo map can make a fruit
half its size; a smaller close-up radius is not taken, since fingers opened too narrow push the
fruit, and one partly hidden in the close-up measures small). A close-up radius larger than the
gripper holds drops the target. Otherwise too the
target is dropped, and the loss reason of a ripe fruit lost so is ``dropped_at_confirming_look``
(docs/FORMATS.md). The harvest loop checks the refined plan's corridor against the map again.

A close-up can only judge what it sees. Leaves hang between the wrist camera and the fruit (the arm
passes them on its way in, the camera 20 cm back does not see through them), so the look measures
how much of the target it sees: ``blocked_share``, the share of the target's disc (projected from the
map's centre and radius) whose depth reading lies well in front of the fruit's near surface (a
missing reading does not count: stereo holes are what phantom fruit are made of), and ``visibility``, the close-up fruit's mask over that disc. A close-up blocked over more
than ``max_blocked_share`` of the disc that shows no fruit there is no evidence that the fruit is
gone, and one that sees less than ``min_visibility`` of the fruit is no evidence of its ripeness
(the part that shows may be its shoulders, the last part to colour): then the plan goes on with the
map's estimate (confirmed, ``reason`` says so), without the refinement where no fruit was seen.
A frame without depth gives no ``blocked_share`` and the look judges as before.

On a crowded plant the pre-grasp pose often looks at a leaf. :meth:`ConfirmingLook.check` takes a
``second_pose`` (the harvest loop passes the targeted look's choice,
:meth:`p2ag.harvest.inspect.TargetedLook.best_pose`: the reachable pose with the clearest line of
sight to the target through the look's occupancy grid): a close-up blocked over more than
``max_blocked_share`` of the disc that would drop the target is taken again from there, and the
second close-up's verdict stands (``Confirmation.second_look``), by the same rules.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from p2ag.decision.pick import GRASP_RADIUS_RANGE_M
from p2ag.harvest.observe import Perception
from p2ag.harvest.robot import Robot
from p2ag.mapping.semantic_map import MapConfig, SemanticMap
from p2ag.mapping.viewpoints import look_from
from p2ag.jsontypes import JsonObject
from p2ag.types import Frame, Fruit, HarvestPlan


@dataclass
class Confirmation:
    """What the confirming look found: ``ok`` (go on with ``plan``, refined) or why not."""

    ok: bool
    reason: str
    plan: HarvestPlan
    offset_m: float | None = None  # from the map's centre to the close-up's
    p_ripe: float | None = None
    radius_m: float | None = None  # the close-up's estimate of the target's radius
    blocked_share: float | None = None  # share of the target's disc hidden by nearer things
    visibility: float | None = None  # the close-up fruit's mask area over the target's projected disc
    frame: Frame | None = None
    wall_s: float = 0.0
    perception_s: float = 0.0
    second_look: bool = False  # the verdict is that of a second close-up from a clear pose

    def to_json(self) -> JsonObject:
        return {"ok": self.ok, "reason": self.reason,
                "offset_m": None if self.offset_m is None else round(self.offset_m, 4),
                "p_ripe": None if self.p_ripe is None else round(self.p_ripe, 4),
                "radius_m": None if self.radius_m is None else round(self.radius_m, 4),
                "blocked_share": None if self.blocked_share is None else round(self.blocked_share, 3),
                "visibility": None if self.visibility is None else round(self.visibility, 3),
                "wall_s": round(self.wall_s, 3), "perception_s": round(self.perception_s, 3), "second_look": self.second_look}


class ConfirmingLook:
    """``ConfirmingLook(perception, min_p_ripe)``: look at a plan's target up close, confirm or drop it."""

    def __init__(self, perception: Perception, min_p_ripe: float = 0.8, max_offset_m: float = 0.02,
                 look_back_m: float = 0.08, max_refine_m: float = 0.015, min_radius_change_m: float = 0.003,
                 max_blocked_share: float = 0.5, min_visibility: float = 0.5, occluder_margin_m: float = 0.02,
                 min_map_views: int = 2, min_refine_radius_share: float = 0.5):
        self.perception = perception
        self.min_p_ripe = float(min_p_ripe)
        self.max_offset_m = float(max_offset_m)
        self.look_back_m = float(look_back_m)  # the camera stands this far behind the pre-grasp pose
        self.max_refine_m = float(max_refine_m)  # the grasp centre moves at most this far
        self.min_radius_change_m = float(min_radius_change_m)  # smaller radius differences keep the map's
        self.max_blocked_share = float(max_blocked_share)  # more of the disc hidden: no evidence the fruit is gone
        self.min_visibility = float(min_visibility)  # less of the fruit seen: no evidence of its ripeness
        self.occluder_margin_m = float(occluder_margin_m)  # depth this much in front of the near surface hides it
        self.min_map_views = int(min_map_views)  # a target seen in fewer views must show in the close-up
        # a close-up fruit smaller than this share of the plan's radius is a part of it (a leaf hides the rest):
        # its centre lies toward that part, so the grasp centre stays where the map has it
        self.min_refine_radius_share = float(min_refine_radius_share)

    def camera_pose(self, plan: HarvestPlan) -> np.ndarray:
        """The camera at the pre-grasp pose (moved back by ``look_back_m``) looking at the grasp centre."""
        c = np.asarray(plan.grasp_center_base_m, float)
        a = np.asarray(plan.approach_dir_base, float)
        a = a / np.linalg.norm(a)
        pre = np.asarray(plan.T_base_pregrasp, float)[:3, 3]
        eye = pre - a * self.look_back_m
        return look_from(eye, c)

    def target_disc(self, frame: Frame, center: np.ndarray, radius: float) -> tuple[float | None, float | None]:
        """``(blocked_share, disc_area_px)`` of a fruit at ``center`` (base frame) of ``radius`` in
        ``frame``: the share of the pixels of its projected disc (the inner 70 % of its radius)
        whose depth lies more than ``occluder_margin_m`` in front of its near surface (missing readings: not),
        and the full disc's area; ``(None, area)`` without depth, ``(None, None)`` without a pose or
        with the fruit behind the camera."""
        if frame.T_base_cam is None:
            return None, None
        T = np.asarray(frame.T_base_cam, float)
        p = T[:3, :3].T @ (np.asarray(center, float) - T[:3, 3])
        z = float(p[2])
        if z <= radius + 1e-3:
            return None, None
        cam = frame.camera
        u, v = cam.fx * p[0] / z + cam.cx, cam.fy * p[1] / z + cam.cy
        rho = 0.5 * (cam.fx + cam.fy) * radius / z
        area = float(np.pi * rho * rho)
        if frame.depth_m is None:
            return None, area
        h, w = frame.depth_m.shape
        r_in = max(0.7 * rho, 1.0)
        y0, y1 = int(max(np.floor(v - r_in), 0)), int(min(np.ceil(v + r_in) + 1, h))
        x0, x1 = int(max(np.floor(u - r_in), 0)), int(min(np.ceil(u + r_in) + 1, w))
        if y0 >= y1 or x0 >= x1:
            return 1.0, area  # the disc lies outside the image: the close-up does not see it
        yy, xx = np.mgrid[y0:y1, x0:x1]
        inside = (xx - u) ** 2 + (yy - v) ** 2 <= r_in * r_in
        if not inside.any():
            return 1.0, area
        d = np.asarray(frame.depth_m, np.float64)[y0:y1, x0:x1][inside]
        # the near surface along the disc's rays lies at about z - radius; nearer readings are something in front
        # a missing reading is not a leaf: stereo holes are also what phantom fruit are made of
        blocked = np.isfinite(d) & (d > 0) & (d < z - radius - self.occluder_margin_m)
        return float(blocked.mean()), area

    def check(self, robot: Robot, plan: HarvestPlan, target: Fruit | None = None,
              second_pose: Callable[[np.ndarray, float], np.ndarray | None] | None = None,
              pose: np.ndarray | None = None) -> Confirmation:
        """Look at ``plan``'s target from :meth:`camera_pose` (or ``pose``) and confirm or drop it.

        With ``second_pose`` (the centre and radius of the target -> a camera pose with a clear line of
        sight to it, or None): a close-up blocked over more than ``max_blocked_share`` of the target
        that would drop it (no fruit seen there, or not seen ripe) is taken again from that pose, and
        the second close-up's verdict stands."""
        first = self._check(robot, plan, target, self.camera_pose(plan) if pose is None else pose)
        if first.ok or second_pose is None or first.blocked_share is None or first.blocked_share <= self.max_blocked_share:
            return first
        c = np.asarray(plan.grasp_center_base_m, float)
        r = float(plan.target_radius_m or (target.radius_m if target is not None else 0.03))
        T = second_pose(c, r)
        if T is None:
            return first
        second = self._check(robot, plan, target, T)
        second.reason = f"blocked from the pre-grasp pose ({100 * first.blocked_share:.0f} %), from a clear pose: {second.reason}"
        second.wall_s += first.wall_s
        second.perception_s += first.perception_s
        second.second_look = True
        return second

    def _check(self, robot: Robot, plan: HarvestPlan, target: Fruit | None, pose: np.ndarray) -> Confirmation:
        t0 = time.perf_counter()
        robot.move_camera(pose)
        frame = robot.capture()
        t1 = time.perf_counter()
        result = self.perception.process(frame, view="confirm")
        # one view, aimed at a fruit the map already holds: the map's rule against unsure single-view
        # detections (phantoms among the four views' fruit) does not apply to it
        smap = SemanticMap(MapConfig(min_single_view_score=0.0))
        smap.add("confirm", result.observations, T_base_cam=frame.T_base_cam, camera=frame.camera)
        seen = smap.fruits()
        perception_s = time.perf_counter() - t1
        c = np.asarray(plan.grasp_center_base_m, float)
        r = float(plan.target_radius_m or (target.radius_m if target is not None else 0.03))

        def done(ok: bool, reason: str, p: HarvestPlan = plan, **kw: Any) -> Confirmation:
            return Confirmation(ok, reason, p, frame=frame, wall_s=time.perf_counter() - t0, perception_s=perception_s, **kw)

        blocked, disc_px = self.target_disc(frame, c, r)
        # the map's own evidence is enough to go on without the close-up's only for a fruit seen in several views
        trusted = target is not None and target.n_views >= self.min_map_views
        hidden = trusted and blocked is not None and blocked > self.max_blocked_share
        f = min(seen, key=lambda s: float(np.linalg.norm(s.center_base_m - c))) if seen else None
        off = float(np.linalg.norm(f.center_base_m - c)) if f is not None else None
        if f is None or off > r + self.max_offset_m:
            if hidden:  # a leaf (or the like) in front of the target: no evidence that it is not there
                return done(True, f"the close-up is blocked ({100 * blocked:.0f} % of the target hidden): "
                                  "going on with the map's estimate", offset_m=off, blocked_share=blocked)
            if f is None:
                return done(False, "the close-up look shows no fruit", blocked_share=blocked)
            return done(False, f"no fruit where the map has the target (nearest {off * 100:.1f} cm away)", offset_m=off,
                        blocked_share=blocked)
        p_ripe = float(f.label_probs.get("ripe", 0.0))
        vis = float(sum(o.area_px for o in f.observations) / disc_px) if disc_px else None
        if p_ripe < self.min_p_ripe:  # the gate's rule for one view: it sees the fruit green
            if trusted and vis is not None and vis < self.min_visibility:  # too little of it shows to judge its ripeness
                return done(True, f"the close-up sees {100 * vis:.0f} % of the target, too little to judge its ripeness "
                                  f"({f.label}, p_ripe {p_ripe:.2f}): going on with the map's", offset_m=off, p_ripe=p_ripe,
                            blocked_share=blocked, visibility=vis)
            return done(False, f"the close-up does not show it ripe ({f.label}, p_ripe {p_ripe:.2f})", offset_m=off, p_ripe=p_ripe,
                        blocked_share=blocked, visibility=vis)
        rf = float(f.radius_m)
        lo, hi = GRASP_RADIUS_RANGE_M
        if rf - r > self.min_radius_change_m and not lo <= rf <= hi:
            return done(False, f"the close-up shows it {100 * rf:.1f} cm in radius: not what the gripper holds",
                        offset_m=off, p_ripe=p_ripe, radius_m=rf, blocked_share=blocked, visibility=vis)
        if rf < self.min_refine_radius_share * r:  # the close-up saw a part of it: keep the map's centre
            return done(True, f"confirmed (the close-up sees a part: {100 * rf:.1f} cm against {100 * r:.1f} cm, "
                              "the grasp centre stays the map's)", offset_m=off, p_ripe=p_ripe, radius_m=rf,
                        blocked_share=blocked, visibility=vis)
        return done(True, "confirmed", self.refined(plan, f.center_base_m, rf), offset_m=off, p_ripe=p_ripe, radius_m=rf,
                    blocked_share=blocked, visibility=vis)

    def refined(self, plan: HarvestPlan, center: np.ndarray, radius: float | None = None) -> HarvestPlan:
        """``plan`` with its grasp centre moved toward ``center`` (at most ``max_refine_m``), same
        approach; with ``radius`` (the close-up's) larger than the plan's by more than
        ``min_radius_change_m``, that radius (the fingers open wider, never narrower)."""
        c0 = np.asarray(plan.grasp_center_base_m, float)
        d = np.asarray(center, float) - c0
        n = float(np.linalg.norm(d))
        if n > self.max_refine_m:
            d *= self.max_refine_m / n
        c = c0 + d
        T_g = np.asarray(plan.T_base_grasp, float).copy()
        T_p = np.asarray(plan.T_base_pregrasp, float).copy()
        T_g[:3, 3] += d
        T_p[:3, 3] += d
        r = plan.target_radius_m
        if radius is not None and (r is None or float(radius) - float(r) > self.min_radius_change_m):
            r = float(radius)
        return replace(plan, grasp_center_base_m=c, T_base_grasp=T_g, T_base_pregrasp=T_p, target_radius_m=r)
