"""Where the camera looks from: viewpoint sources for :class:`~p2ag.harvest.loop.HarvestLoop` and ``p2ag plan``.

A :class:`ViewpointSource` hands out the views of one look, one at a time, and may read what the
views so far captured (depth, segmentation, observations) to choose the next; it never reads a
simulator's truth. The sources (``--viewpoints``):

- ``quarter-sphere``: the paper's four fixed stops (left, centre, right, top), the default;
- ``sphere8``: a denser fixed sphere, the four plus far left, far right, low left and low right;
- ``random8``: the four, then random reachable poses from the planner's candidate set until eight;
- ``nbv``: the four, then the next best view (:class:`NextBestView`): the reachable candidate pose
  (from the side and a little below or above the plant, or aimed at a cluster of fruit seen so
  far) expected to reveal the most unseen plant volume where fruit can hang, as long as the
  expected gain is above a threshold, up to ``max_views``.

:func:`observe_source` runs one look with a source (the loop's look); :func:`make_viewpoint_source`
builds a source by name around a plant centroid.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np
from scipy.ndimage import distance_transform_edt

from p2ag.choices import VIEWPOINT_SOURCES
from p2ag.decision.grasp import GraspPlanner
from p2ag.errors import InputError
from p2ag.harvest.observe import Look, Perception, ViewCapture, capture_view, finish_look
from p2ag.harvest.robot import Robot
from p2ag.mapping.occupancy import UNKNOWN_OCCUPANCY, GridBox, OccupancyGrid
from p2ag.mapping.semantic_map import MapConfig, SemanticMap
from p2ag.mapping.viewpoints import Viewpoint, axes_meeting_point, look_from, quarter_sphere_viewpoints, sphere_point

DEFAULT_MAX_VIEWS = 8


@runtime_checkable
class ViewpointSource(Protocol):
    """One look's views, one at a time.

    - ``name``: the source's name (``--viewpoints``);
    - ``viewpoints``: the named poses known before a look (the decision's approach directions use them);
    - ``start()``: a new look begins (a planner forgets the last look's grid);
    - ``next_view(captures)``: the next viewpoint after ``captures`` (the views so far), or None to end the look.
    """

    name: str
    viewpoints: list[Viewpoint]

    def start(self) -> None: ...

    def next_view(self, captures: Sequence[ViewCapture]) -> Viewpoint | None: ...


class FixedViewpoints:
    """Always the same views, in order (``quarter-sphere``, ``sphere8``, or recorded frames);
    ``known`` (default: the views) are the poses the decision may approach from."""

    def __init__(self, viewpoints: Sequence[Viewpoint], name: str = "quarter-sphere", known: Sequence[Viewpoint] | None = None):
        self.views = list(viewpoints)
        self.viewpoints = list(self.views if known is None else known)
        self.name = name

    def start(self) -> None:
        pass

    def next_view(self, captures: Sequence[ViewCapture]) -> Viewpoint | None:
        k = len(captures)
        return self.views[k] if k < len(self.views) else None


def observe_source(robot: Robot, perception: Perception, source: ViewpointSource, seed: int = 0,
                   max_views: int = 64, map_config: MapConfig | None = None) -> Look:
    """One look: the source's views in turn, each captured, perceived and mapped; the time spent in
    the source's ``next_view`` is ``Look.planning_s`` (wall) and ``Look.planning_cpu_s`` (CPU time of
    the calling thread, where the source plans). The map keeps to the plant's region around
    the point where the source's known views (``source.viewpoints``) look together, as
    :func:`~p2ag.harvest.observe.observe_views` does: a planned view that also sees a neighbouring
    plant maps none of its fruit. ``map_config``: the map's other settings (the default's otherwise)."""
    centre = axes_meeting_point([vp.T_base_cam for vp in source.viewpoints])
    smap = SemanticMap(dataclasses.replace(map_config or MapConfig(), roi_center_m=None if centre is None else tuple(float(x) for x in centre)),
                       seed=int(seed))
    captures: list[ViewCapture] = []
    perception_s = capture_s = planning_s = planning_cpu_s = 0.0
    source.start()
    while len(captures) < max_views:
        # CPU time of this thread (the planner's): the process's would add the segmenter's worker
        # threads, which keep spinning for a while after each frame
        t0, c0 = time.perf_counter(), time.thread_time()
        vp = source.next_view(captures)
        planning_s += time.perf_counter() - t0
        planning_cpu_s += time.thread_time() - c0
        if vp is None:
            break
        cap, dc, dp = capture_view(robot, perception, vp, smap)
        captures.append(cap)
        capture_s += dc
        perception_s += dp
    look = finish_look(captures, smap, perception_s, capture_s)
    look.planning_s = planning_s
    look.planning_cpu_s = planning_cpu_s
    look.planned_views = max(0, len(captures) - len(getattr(source, "initial", captures)))
    return look


# ----------------------------------------------------------------------------- poses
def sphere8_viewpoints(centroid_base_m: np.ndarray, radius: float = 0.45, towards_robot: np.ndarray = (-1.0, 0.0, 0.0)) -> list[Viewpoint]:
    """The quarter sphere's four stops, then ``far_left`` / ``far_right`` (azimuth +-65 deg) and
    ``low_left`` / ``low_right`` (+-30 deg, 25 deg below the centroid)."""
    c = np.asarray(centroid_base_m, float).reshape(3)
    out = quarter_sphere_viewpoints(c, radius=radius, towards_robot=towards_robot)
    for name, az, el in (("far_left", 65.0, 0.0), ("far_right", -65.0, 0.0), ("low_left", 30.0, -25.0), ("low_right", -30.0, -25.0)):
        eye = sphere_point(c, np.asarray(towards_robot, float), radius, math.radians(az), math.radians(el))
        out.append(Viewpoint(name, look_from(eye, c), c.copy()))
    return out


#: The planner's candidate poses around the plant (see :func:`candidate_viewpoints`): sideways and a
#: little below or above, not steeply from above (the quarter sphere's ``top`` already looks down,
#: and a crowded plant's fruit hide behind the leaves hung in front of the trusses, which a view
#: from the side sees past).
CANDIDATE_RADII = (0.3, 0.45)
CANDIDATE_AZIMUTHS_DEG = (-75.0, -65.0, -45.0, -25.0, 0.0, 25.0, 45.0, 65.0, 75.0)
CANDIDATE_ELEVATIONS_DEG = (-25.0, 0.0, 25.0)
#: Poses aimed at each cluster of fruit seen so far (:meth:`NextBestView.target_candidates`).
TARGET_RADII = (0.38,)
TARGET_AZIMUTHS_DEG = (-70.0, -50.0, 50.0, 70.0)
TARGET_ELEVATIONS_DEG = (-20.0, 0.0, 20.0)


def candidate_viewpoints(centroid_base_m: np.ndarray, radii: Sequence[float] = CANDIDATE_RADII,
                         azimuths_deg: Sequence[float] = CANDIDATE_AZIMUTHS_DEG,
                         elevations_deg: Sequence[float] = CANDIDATE_ELEVATIONS_DEG,
                         towards_robot: np.ndarray = (-1.0, 0.0, 0.0), prefix: str = "nbv") -> list[Viewpoint]:
    """The planner's candidate poses: spheres of ``radii`` around the centroid (or any look-at
    point) on the robot's side, every azimuth and elevation, looking at it; named
    ``nbv_r30_a-75_e-25`` etc. (``prefix`` instead of ``nbv``)."""
    c = np.asarray(centroid_base_m, float).reshape(3)
    out = []
    for r in radii:
        for az in azimuths_deg:
            for el in elevations_deg:
                eye = sphere_point(c, np.asarray(towards_robot, float), float(r), math.radians(az), math.radians(el))
                out.append(Viewpoint(f"{prefix}_r{round(100 * r)}_a{az:+.0f}_e{el:+.0f}", look_from(eye, c), c.copy()))
    return out


def fruit_clusters(points: np.ndarray, link_m: float = 0.1) -> list[np.ndarray]:
    """Centres of the clusters of ``points`` (N, 3): single linkage at ``link_m`` (a truss's fruit
    hang within a few centimetres of each other), largest cluster first."""
    pts = np.asarray(points, float).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return []
    label = -np.ones(n, int)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) <= link_m
    k = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        stack, label[i] = [i], k
        while stack:
            j = stack.pop()
            for m in np.nonzero(d[j] & (label < 0))[0]:
                label[m] = k
                stack.append(int(m))
        k += 1
    groups = [pts[label == g] for g in range(k)]
    groups.sort(key=len, reverse=True)
    return [g.mean(axis=0) for g in groups]


def camera_reach(robot: Robot) -> Callable[[np.ndarray], bool]:
    """Whether the arm can put its camera at a pose: ``Robot.can_reach`` of the tool pose that
    carries the camera there (the robot's ``T_cam_tool``, when it has one; else the pose itself)."""
    T_cam_tool = getattr(robot, "T_cam_tool", None)
    if T_cam_tool is None:
        return lambda T: bool(robot.can_reach([np.asarray(T, float)]))
    M = np.asarray(T_cam_tool, float)
    return lambda T: bool(robot.can_reach([np.asarray(T, float) @ M]))


def within_reach_limits(robot: Robot, T_base_cam: np.ndarray, planner: GraspPlanner | None = None) -> bool:
    """The grasp planner's geometric reach (the arm's limits in ``robot.grasp_config``) of the tool
    that carries the camera to ``T_base_cam``: a cheap test before IK."""
    T_cam_tool = getattr(robot, "T_cam_tool", None)
    T = np.asarray(T_base_cam, float) @ (np.eye(4) if T_cam_tool is None else np.asarray(T_cam_tool, float))
    return bool((planner or GraspPlanner(robot.grasp_config)).geometric_reach(T[:3, 3]))


# ----------------------------------------------------------------------------- planners
def _pose_key(vp: Viewpoint) -> tuple:
    """A pose, to the millimetre (eye and look-at point): the key of the reach answers."""
    e, t = vp.T_base_cam[:3, 3], vp.target_base_m
    return (round(1000 * float(e[0])), round(1000 * float(e[1])), round(1000 * float(e[2])),
            round(1000 * float(t[0])), round(1000 * float(t[1])), round(1000 * float(t[2])))


class _CandidatePicker:
    """The initial views, then candidates chosen by :meth:`choose` (reachable, not taken before)."""

    name = "candidates"

    def __init__(self, initial: Sequence[Viewpoint], candidates: Sequence[Viewpoint],
                 reach: Callable[[np.ndarray], bool] | None, max_views: int, known: Sequence[Viewpoint] | None = None):
        if max_views < 1:
            raise ValueError("max_views must be at least 1")
        self.initial = list(initial)
        self.viewpoints = list(initial if known is None else known)
        self.candidates = list(candidates)
        self.reach = reach
        self.max_views = int(max_views)
        self._reach_cache: dict[tuple, bool] = {}  # by pose (the aimed poses' names are reused from look to look)
        self.taken: list[str] = []

    def start(self) -> None:
        self.taken = []

    def reachable(self, vp: Viewpoint) -> bool:
        if self.reach is None:
            return True
        key = _pose_key(vp)
        if key not in self._reach_cache:
            self._reach_cache[key] = bool(self.reach(vp.T_base_cam))
        return self._reach_cache[key]

    def next_view(self, captures: Sequence[ViewCapture]) -> Viewpoint | None:
        k = len(captures)
        if k >= self.max_views:
            return None
        if k < len(self.initial):
            vp = self.initial[k]
        else:
            vp = self.choose(captures)
        if vp is not None:
            self.taken.append(vp.name)
        return vp

    def open_candidates(self) -> list[Viewpoint]:
        return [c for c in self.candidates if c.name not in self.taken]

    def choose(self, captures: Sequence[ViewCapture]) -> Viewpoint | None:
        raise NotImplementedError


class RandomViewpoints(_CandidatePicker):
    """``random8``: the initial views, then reachable candidates drawn at random (seeded)."""

    name = "random8"

    def __init__(self, initial: Sequence[Viewpoint], candidates: Sequence[Viewpoint],
                 reach: Callable[[np.ndarray], bool] | None, max_views: int = DEFAULT_MAX_VIEWS, seed: int = 0,
                 known: Sequence[Viewpoint] | None = None):
        super().__init__(initial, candidates, reach, max_views, known)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x8A4D]))

    def choose(self, captures: Sequence[ViewCapture]) -> Viewpoint | None:
        cands = self.open_candidates()
        for i in self.rng.permutation(len(cands)):
            if self.reachable(cands[int(i)]):
                return cands[int(i)]
        return None


class NextBestView(_CandidatePicker):
    """``nbv``: after the initial views, the candidate with the largest expected gain.

    Every new capture's depth goes into an :class:`~p2ag.mapping.occupancy.OccupancyGrid`; the
    voxels weigh by where fruit can hang: ``zone_weight`` anywhere in the band of heights the
    fruit seen so far hang in (+- ``zone_margin_m``), plus ``exp(-d^2 / 2 sigma^2)`` at distance
    ``d`` from the nearest fruit point seen (a truss carries several: hidden fruit hang near
    seen ones), and nothing farther than ``plant_radius_m`` from the plant's axis ``plant_xy_m``
    (when given: the neighbours' leaves hide no fruit of this plant). Besides the fixed candidates,
    ``target_poses`` (when given) adds poses aimed at each cluster of fruit seen so far
    (:meth:`target_candidates`). The candidates are ranked by :meth:`OccupancyGrid.expected_gain` and the first
    one the arm reaches is the next view; the look ends when the best gain is below ``min_gain_m3``
    or at ``max_views``. ``stats`` keeps each choice's gain and planning time.
    """

    name = "nbv"

    def __init__(self, initial: Sequence[Viewpoint], candidates: Sequence[Viewpoint], box: GridBox,
                 reach: Callable[[np.ndarray], bool] | None = None, max_views: int = DEFAULT_MAX_VIEWS,
                 min_gain_m3: float = 1e-4, sigma_m: float = 0.08, zone_weight: float = 0.1,
                 zone_margin_m: float = 0.1, plant_xy_m: Sequence[float] | None = None, plant_radius_m: float = 0.3,
                 step_px: int = 12, gain_rays: tuple[int, int] = (8, 6), max_reach_checks: int = 6,
                 known: Sequence[Viewpoint] | None = None,
                 target_poses: Callable[[np.ndarray, str], list[Viewpoint]] | None = None, max_targets: int = 4,
                 target_move_m: float = 0.04, unknown_occupancy: float = UNKNOWN_OCCUPANCY):
        super().__init__(initial, candidates, reach, max_views, known)
        self.box = box
        self.min_gain_m3 = float(min_gain_m3)
        self.sigma_m, self.zone_weight, self.zone_margin_m = float(sigma_m), float(zone_weight), float(zone_margin_m)
        self.plant_xy_m = None if plant_xy_m is None else np.asarray(plant_xy_m, float).reshape(2)
        self.plant_radius_m = float(plant_radius_m)
        self.step_px, self.gain_rays, self.max_reach_checks = int(step_px), tuple(gain_rays), int(max_reach_checks)
        self.target_poses, self.max_targets, self.target_move_m = target_poses, int(max_targets), float(target_move_m)
        self.unknown_occupancy = float(unknown_occupancy)
        self._fixed = list(self.candidates)
        self.targets: list[np.ndarray] = []
        self._cand_T = np.stack([c.T_base_cam for c in self.candidates]) if self.candidates else np.zeros((0, 4, 4))
        self.grid = OccupancyGrid(box, step_px)
        self._integrated = 0
        self.stats: list[dict[str, float | str]] = []
        self._centers = box.centers().reshape(-1, 3)

    def _fruit_points(self, captures: Sequence[ViewCapture]) -> np.ndarray:
        return np.array([o.xyz_base_m for c in captures for o in c.observations if o.xyz_base_m is not None], float).reshape(-1, 3)

    def target_candidates(self, captures: Sequence[ViewCapture]) -> None:
        """Add poses aimed at the clusters of fruit seen so far (``target_poses`` of each cluster's
        centre, at most ``max_targets`` clusters, largest first; a cluster within ``target_move_m``
        of one already aimed at adds nothing): a truss seen in part hides the rest of its fruit
        near the part seen, and a close view from the side looks past the leaves in front of it."""
        if self.target_poses is None:
            return
        added = False
        for c in fruit_clusters(self._fruit_points(captures))[: self.max_targets]:
            if any(np.linalg.norm(c - t) < self.target_move_m for t in self.targets):
                continue
            if self.plant_xy_m is not None and np.linalg.norm(c[:2] - self.plant_xy_m) > self.plant_radius_m:
                continue
            self.targets.append(c)
            self.candidates += self.target_poses(c, f"nbvt{len(self.targets) - 1}")
            added = True
        if added:
            self._cand_T = np.stack([v.T_base_cam for v in self.candidates])

    def start(self) -> None:
        super().start()
        self.grid = OccupancyGrid(self.box, self.step_px)
        self._integrated = 0
        self.candidates = list(self._fixed)
        self.targets = []
        self._cand_T = np.stack([c.T_base_cam for c in self.candidates]) if self.candidates else np.zeros((0, 4, 4))

    def _integrate(self, captures: Sequence[ViewCapture]) -> None:
        for c in captures[self._integrated:]:
            if c.frame.depth_m is not None and c.frame.T_base_cam is not None:
                self.grid.integrate(c.frame.depth_m, c.frame.camera, c.frame.T_base_cam)
        self._integrated = len(captures)

    def weights(self, captures: Sequence[ViewCapture]) -> np.ndarray:
        """Per voxel: how likely fruit hang there, from the fruit points seen so far (see the class doc)."""
        pts = self._fruit_points(captures)
        if len(pts) == 0:
            return np.ones(self.grid.log_odds.size, np.float32)
        z = self._centers[:, 2]
        band = (z >= pts[:, 2].min() - self.zone_margin_m) & (z <= pts[:, 2].max() + self.zone_margin_m)
        seeds = np.ones(self.box.shape, bool)
        idx = self.box.flat_index(pts)
        seeds.reshape(-1)[idx[idx >= 0]] = False
        if seeds.all():
            near = np.zeros(self.grid.log_odds.size)
        else:
            d = distance_transform_edt(seeds) * self.box.voxel_m
            near = np.exp(-0.5 * (d.reshape(-1) / self.sigma_m) ** 2)
        w = self.zone_weight * band + near
        if self.plant_xy_m is not None:  # fruit hang on this plant: not in the neighbours' leaves
            w = w * (np.linalg.norm(self._centers[:, :2] - self.plant_xy_m, axis=1) <= self.plant_radius_m)
        return w.astype(np.float32)

    def choose(self, captures: Sequence[ViewCapture]) -> Viewpoint | None:
        t0 = time.perf_counter()
        self._integrate(captures)
        self.target_candidates(captures)
        cands = self.open_candidates()
        if not cands or not captures:
            return None
        # taken views, and those the arm is already known not to reach, need no gain
        keep = np.array([c.name not in self.taken and self._reach_cache.get(_pose_key(c), True) for c in self.candidates])
        if not keep.any():
            self.stats.append({"view": "", "gain_m3": 0.0, "planning_s": time.perf_counter() - t0, "reach_checks": 0, "reach_s": 0.0})
            return None
        gains = np.full(len(self.candidates), -1.0)
        gains[keep] = self.grid.expected_gain(self.weights(captures), self._cand_T[keep], captures[-1].frame.camera,
                                              rays=self.gain_rays, unknown_occupancy=self.unknown_occupancy)
        order = np.argsort(-gains)
        chosen, checks = None, 0
        t1 = time.perf_counter()
        for i in order:
            if gains[i] < self.min_gain_m3 or checks >= self.max_reach_checks:
                break
            checks += 1
            if self.reachable(self.candidates[int(i)]):
                chosen = self.candidates[int(i)]
                break
        reach_s = time.perf_counter() - t1
        self.stats.append({"view": chosen.name if chosen else "", "gain_m3": float(gains[order[0]]) if len(order) else 0.0,
                           "planning_s": time.perf_counter() - t0, "reach_checks": checks, "reach_s": reach_s})
        return chosen


# ----------------------------------------------------------------------------- by name
def plant_box(centroid_base_m: np.ndarray, voxel_m: float = 0.03) -> GridBox:
    """The grid box around a plant's fruit centroid: 0.7 m deep (along x), 0.9 m wide, 0.9 m high."""
    return GridBox.around(np.asarray(centroid_base_m, float) + np.array([0.05, 0.0, 0.0]), np.array([0.35, 0.45, 0.45]), voxel_m)


def make_viewpoint_source(kind: str, centroid_base_m: np.ndarray, robot: Robot | None = None, radius: float = 0.45,
                          max_views: int | None = None, seed: int = 0, towards_robot: np.ndarray = (-1.0, 0.0, 0.0),
                          min_gain_m3: float | None = None, **planner: object) -> ViewpointSource:
    """The source ``kind`` (:data:`VIEWPOINT_SOURCES`) around a plant centroid; ``robot`` gives the
    reach of the planned poses; ``max_views`` caps random8 and nbv (default 8) and shortens the fixed ones.
    ``planner`` (tuning): ``radii``, ``azimuths_deg``, ``elevations_deg`` of the fixed candidates;
    ``target_radii``, ``target_azimuths_deg``, ``target_elevations_deg`` of the poses aimed at seen
    fruit (``fruit_targets=False``: none); the rest go to :class:`NextBestView`."""
    if kind not in VIEWPOINT_SOURCES:
        raise InputError(f"must be one of {', '.join(VIEWPOINT_SOURCES)}, got {kind!r}", option="viewpoints")
    if max_views is not None and max_views < 1:
        raise InputError(f"must be at least 1, got {max_views}", option="max_views")
    c = np.asarray(centroid_base_m, float).reshape(3)
    quarter = quarter_sphere_viewpoints(c, radius=radius, towards_robot=towards_robot)
    if kind in ("quarter-sphere", "sphere8"):
        vps = quarter if kind == "quarter-sphere" else sphere8_viewpoints(c, radius, towards_robot)
        return FixedViewpoints(vps[:max_views] if max_views else vps, kind, known=quarter)
    budget = DEFAULT_MAX_VIEWS if max_views is None else int(max_views)
    reach = camera_reach(robot) if robot is not None else None
    opts = dict(planner)
    cand_kw = {k: opts.pop(k) for k in ("radii", "azimuths_deg", "elevations_deg") if k in opts}
    tgt_kw = {k[len("target_"):]: opts.pop(k) for k in ("target_radii", "target_azimuths_deg", "target_elevations_deg") if k in opts}
    tgt_kw = {"radii": TARGET_RADII, "azimuths_deg": TARGET_AZIMUTHS_DEG, "elevations_deg": TARGET_ELEVATIONS_DEG, **tgt_kw}
    fruit_targets = bool(opts.pop("fruit_targets", True))

    limits = None if robot is None else GraspPlanner(robot.grasp_config)

    def in_limits(vps: list[Viewpoint]) -> list[Viewpoint]:
        # the arm's reach limits first (cheap); IK only for the poses a planner picks
        return vps if robot is None else [v for v in vps if within_reach_limits(robot, v.T_base_cam, limits)]

    cands = in_limits(candidate_viewpoints(c, towards_robot=towards_robot, **cand_kw))  # type: ignore[arg-type]
    if kind == "random8":
        return RandomViewpoints(quarter, cands, reach, budget, seed=seed)
    if min_gain_m3 is not None:
        opts["min_gain_m3"] = float(min_gain_m3)

    def aimed(target: np.ndarray, prefix: str) -> list[Viewpoint]:
        return in_limits(candidate_viewpoints(target, towards_robot=towards_robot, prefix=prefix, **tgt_kw))  # type: ignore[arg-type]

    return NextBestView(quarter, cands, plant_box(c), reach, budget, plant_xy_m=c[:2],
                        target_poses=aimed if fruit_targets else None, **opts)  # type: ignore[arg-type]


def recorded_source(kind: str, viewpoints: Sequence[Viewpoint], max_views: int | None = None, seed: int = 0) -> ViewpointSource:
    """A source over recorded views (``p2ag plan``): ``quarter-sphere`` takes them all in order;
    ``random8`` and ``nbv`` start with the first and choose the rest among the recorded ones
    (NBV's grid spans the views' look-at points)."""
    vps = list(viewpoints)
    if kind == "quarter-sphere":
        return FixedViewpoints(vps[:max_views] if max_views else vps, kind)
    if kind == "sphere8":
        raise InputError("sphere8 needs an arm to move the camera; recorded views allow quarter-sphere, random8 or nbv", option="viewpoints")
    if kind not in VIEWPOINT_SOURCES:
        raise InputError(f"must be one of {', '.join(VIEWPOINT_SOURCES)}, got {kind!r}", option="viewpoints")
    budget = len(vps) if max_views is None else min(int(max_views), len(vps))
    if kind == "random8":
        return RandomViewpoints(vps[:1], vps[1:], None, budget, seed=seed, known=vps)
    centre = np.mean([v.target_base_m for v in vps], axis=0)
    return NextBestView(vps[:1], vps[1:], plant_box(centre), None, budget, known=vps)
