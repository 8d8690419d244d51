"""The semantic map of one plant: every observation from every view, fused into fruits.

Flow: ``SemanticMap.add(view, observations, T_base_cam, camera)`` once per viewpoint (any order,
any number of views), then ``fruits()``. Each observation gets its own centre estimate first (a
sphere fitted to its masked depth points with half its measured width as radius prior, or the
surface point pushed back along the viewing ray), then observations of a new view are
associated with the existing tracks one-to-one by the Hungarian method, gated on the distance
between centres relative to the fruit's size. A track's fruit is a sphere fitted to the pooled
points of all its observations; its label probabilities are the area-weighted mean of its
observations'.

The map never invents a position. A detection without depth, or whose depth lies outside the
camera's working range (``MapConfig.working_range_m``), is not mapped, and its ``not_mapped`` says
why. A sphere fit is only used when it is well posed (enough points, a patch curved enough for
its curvature to stand out of the depth noise) and its answer agrees with the points: radius near
the width's, centre behind the seen surface and within the radius of it, small residuals
(:meth:`SemanticMap._check_fit`); otherwise the observation's centre is its surface point pushed
back along the viewing ray by the radius prior. A fused fruit always lies within
:meth:`MapConfig.bound_m` (its radius plus the depth model's error plus a margin) of the 3D
points of the observations it was fused from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from p2ag import LABELS
from p2ag.geometry.measure import DEFAULT_WORKING_RANGE_M, out_of_range_reason
from p2ag.mapping.sphere import RADIUS_BOUNDS_M, SphereFit, fit_sphere, fit_spheroid
from p2ag.mapping.surface_colour import SurfaceColour, surface_coloured_share
from p2ag.types import CameraIntrinsics, Fruit, FruitObservation

DEFAULT_RADIUS_M = 0.03
MIN_FIT_POINTS = 12
#: the rules of a view's radius before its sphere fit (``MapConfig.radius_prior``)
RADIUS_PRIORS = ("width", "fallback", "outline")


@dataclass
class _Placed:
    """An observation with its own estimate of the fruit centre and radius (base frame)."""

    obs: FruitObservation
    center: np.ndarray
    radius: float
    view_dir: np.ndarray | None  # unit, camera -> fruit
    fit: str = "fit"  # "fit", or why the sphere fit was not used (the centre is then the pushed-back surface point)
    rms_m: float | None = None  # the fit's residual rms, when it was used


@dataclass
class _View:
    name: str
    T_base_cam: np.ndarray | None
    camera: CameraIntrinsics | None
    n_observations: int = 0


@dataclass
class MapConfig:
    gate_factor: float = 1.0  # accept a match when dist < gate_factor * radius + gate_abs_m
    gate_abs_m: float = 0.006
    prior_weight: float = 0.3  # weight of the radius prior in the sphere fits
    min_views: int = 1  # fruits seen in fewer views are dropped from fruits()
    # a fruit seen in one view only is dropped when its sphere fit ran onto the smallest radius
    # (a sliver of mask, whose depth is mostly background or holes: its centre is unreliable)
    drop_single_view_slivers: bool = True
    max_points_per_fit: int = 1200
    #: a fruit seen in one view only whose mask holds valid depth in less than this share of its pixels
    #: is dropped: with stereo depth such "fruit" are mostly holes and mismatches fused into a sphere
    min_single_view_depth_frac: float = 0.5
    #: a fruit seen in one view only whose detection scored below this is dropped: on the first looks of tuning
    #: plants 200..259 such fruit were mostly phantoms (15 of 19 had no fruit under their mask;
    #: benchmarks/bench_ripeness_fusion.py), where a real fruit is mostly seen again from another view
    min_single_view_score: float = 0.4
    #: depths the camera measures reliably; detections outside are not mapped
    working_range_m: tuple[float, float] = DEFAULT_WORKING_RANGE_M
    #: depth error model, sigma(z) = depth_sigma0_m + depth_sigma_z2 * z^2 (a stereo camera's is larger)
    depth_sigma0_m: float = 0.001
    depth_sigma_z2: float = 0.01
    bound_margin_m: float = 0.01  # added to radius + 3 sigma(z) in :meth:`bound_m`
    fit_radius_tolerance: float = 0.4  # a fit's radius may differ from the width's by this share
    min_sagitta_sigmas: float = 1.5  # a patch whose expected sagitta is below this many sigmas is near-planar
    #: the plant's region: detections whose surface point lies farther than ``roi_radius_m`` from
    #: ``roi_center_m`` (the point the viewpoints look at) belong to another plant and are not mapped
    roi_center_m: tuple[float, float, float] | None = None
    roi_radius_m: float = 0.5
    #: two tracks whose centres are closer than this share of their radii's sum are one fruit (two real
    #: fruit cannot interpenetrate): a mask split in two, or views that placed one fruit apart. 0.9 since
    #: 2026-12-21 (was 0.7): on the first looks of tuning plants 200..259 (ideal depth) and 200..229 (stereo)
    #: it removed 4 and 1 map fruit that stood for no fruit of their own (masks mostly off any fruit, or a
    #: second track of one already mapped) within 0.7-0.9 radius sums of a real one, and cost no real fruit
    #: (benchmarks/bench_ripeness_fusion.py --map-before merge_factor=0.7; docs/RESULTS.md). On the held-out
    #: plants 4000..4019 it gained nothing (ideal: one real fruit fewer matched)
    merge_factor: float = 0.9
    #: a mask with less of its outline free than this is a part of its fruit: its outline radius is then at least
    #: ``enclosing_radius_share`` of its enclosing circle's (:func:`outline_radius`). Chosen on the segmenter's masks
    #: of tuning plants against the renderer's silhouettes (benchmarks/diag_outline_radius.py, docs/RESULTS.md): on
    #: dense plants 2221, 2224, 2235, 2244 half the width measured fruit seen 50-80 % 29 % small (median), this rule
    #: 7 %; fruit seen over 80 %: +1 % and +3 % (the enclosing circle alone +8 %: the masks overreach whole fruit)
    complete_edge_share: float = 0.8
    enclosing_radius_share: float = 0.93
    #: each view's radius before its sphere fit (the fit's prior, and the view's radius where the fit is
    #: ill-posed or rejected): ``width`` (half the mask's width on its centroid row, the paper's measure),
    #: ``fallback`` (the fit's prior as ``width``, the view's radius where the fit fails as ``outline``) or
    #: ``outline`` (:func:`outline_radius`: at least the enclosing circle's share where the mask is cut). The other
    #: two measure radii better (fewer partly hidden fruit measured small, with stereo depth most of all;
    #: benchmarks/diag_map_radius.py) but pass more fruit too small for the gripper, and in the harvest on tuning
    #: plants (benchmarks/bench_map_radius_harvest.py; docs/RESULTS.md, section "Harvest: the map's radius rule
    #: (tuning plants)") ``fallback`` picked more with ideal depth (81 against 77 of 116) but not with stereo depth
    #: (68 against 69, one wrong pick more) and fewer on crowded plants (33 against 38 of 82); ``outline`` as many or
    #: fewer (77, 62, 32; larger radii leave less clearance). Controls, not shipped
    radius_prior: str = "width"
    #: fit a spheroid (stem axis vertical) to the pooled points of each fruit labelled ripe, for its radius across
    #: (``Fruit.grip_radius_m``): a sphere fit of a flattened fruit's visible side returns a radius between its
    #: radius across and its height, by where it was seen from, and the gripper's range is about the radius across
    #: (benchmarks/bench_grip_radius.py; docs/RESULTS.md, section "Map: a fruit's radius across, from a spheroid fit")
    grip_fit: bool = True
    #: the spheroid's radius across is kept only within this share of the sphere's radius (a larger change is a
    #: fit that ran onto a neighbour's or a leaf's points) and when the points kept lie within ``grip_fit_max_rms_m``
    #: of it (rms): with stereo depth, whose surfaces are smoothed, the fit is refused and the sphere's radius stands
    grip_fit_tolerance: float = 0.15
    grip_fit_max_rms_m: float = 0.0007
    #: where the spheroid fit is refused, a ripe fruit's radius across (``Fruit.grip_radius_m``) is the median of its
    #: views' own radii when that is larger than the fused sphere's: with stereo depth the joint fit over the views'
    #: points came out 1.5-2.5 mm under the views' radii for small fruit (docs/RESULTS.md, section "Map: why small
    #: fruit are not graspable with stereo depth (diagnosis, tuning plants)"). On since 2026-12-25: alone it picked 8
    #: more on tuning plants with stereo depth for 2 more half-ripe wrong picks (benchmarks/bench_border_views.py),
    #: with the gate's surface checks 5 more and none (benchmarks/bench_shoulders.py)
    grip_views_floor: bool = True

    def __post_init__(self) -> None:
        if self.radius_prior not in RADIUS_PRIORS:
            raise ValueError(f"MapConfig.radius_prior must be one of {', '.join(RADIUS_PRIORS)}, got {self.radius_prior!r}")

    def depth_sigma_m(self, depth_m: float | None) -> float:
        z = 0.5 if depth_m is None or not math.isfinite(depth_m) else float(depth_m)
        return self.depth_sigma0_m + self.depth_sigma_z2 * z * z

    def bound_m(self, radius_m: float, depth_m: float | None) -> float:
        """How far a fused centre may lie from the nearest 3D point of an observation at ``depth_m``:
        the fruit's radius plus the depth model's error (3 sigma) plus ``bound_margin_m``."""
        return float(radius_m) + 3.0 * self.depth_sigma_m(depth_m) + self.bound_margin_m


def _points(obs: FruitObservation) -> np.ndarray:
    """An observation's finite 3D points (base frame); its surface point when it has no cloud."""
    P = obs.points_base_m if obs.points_base_m is not None and len(obs.points_base_m) else obs.xyz_base_m
    if P is None:
        return np.zeros((0, 3))
    P = np.asarray(P, float).reshape(-1, 3)
    return P[np.all(np.isfinite(P), axis=1)]


def outline_radius(obs: FruitObservation, config: "MapConfig | None" = None) -> float | None:
    """One view's estimate of its fruit's size from the mask's outline (None without a width).

    Half the width on the centroid row, the paper's measure, when the mask shows the fruit's outline (at
    least ``MapConfig.complete_edge_share`` of it is the fruit's own edge). A partly hidden fruit's width
    is a chord: then at least ``MapConfig.enclosing_radius_share`` of the radius of the smallest circle
    enclosing its mask (a part keeps that circle where it shrinks the width; the share takes out the
    segmenter's masks' overreach on whole fruit)."""
    cfg = config or MapConfig()
    half = 0.5 * float(obs.width_m) if obs.width_m is not None and np.isfinite(obs.width_m) else None
    enc = obs.enclosing_radius_m
    partial = obs.edge_free_share is not None and obs.edge_free_share < cfg.complete_edge_share
    if partial and enc is not None and math.isfinite(enc) and enc > 0:
        return max(half or 0.0, cfg.enclosing_radius_share * float(enc))
    return half


def grip_radius(clouds: Sequence[np.ndarray], center: np.ndarray, radius: float, config: MapConfig | None = None) -> float | None:
    """A fruit's radius across (``Fruit.grip_radius_m``): the equatorial radius of a spheroid (axis: the base
    frame's z) through its views' pooled points (:func:`p2ag.mapping.sphere.fit_spheroid`, started from the
    sphere's ``center`` and ``radius``), when the fit is accepted (``MapConfig.grip_fit_tolerance``,
    ``grip_fit_max_rms_m``); else None."""
    cfg = config or MapConfig()
    pts = [np.asarray(c, float).reshape(-1, 3) for c in clouds if len(c)]
    if not pts:
        return None
    fit = fit_spheroid(np.concatenate(pts), center, radius)
    if fit is None or abs(fit.equatorial_radius - radius) > cfg.grip_fit_tolerance * radius or fit.rms_m > cfg.grip_fit_max_rms_m:
        return None
    return float(fit.equatorial_radius)


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


class SemanticMap:
    """Observations of one plant from several views, and the fruits they fuse into."""

    def __init__(self, config: MapConfig | None = None, seed: int = 0):
        self.config = config or MapConfig()
        self.views: dict[str, _View] = {}
        self.observations: list[FruitObservation] = []  # every observation ever added
        self.unplaced: list[FruitObservation] = []  # not mapped (no depth, out of range): recorded, not fused
        self._tracks: list[list[_Placed]] = []
        self._rng = np.random.default_rng(seed)
        self._fruits: list[Fruit] | None = None

    # ------------------------------------------------------------------ adding
    def add(
        self,
        view: str,
        observations: Sequence[FruitObservation],
        T_base_cam: np.ndarray | None = None,
        camera: CameraIntrinsics | None = None,
    ) -> None:
        """Record one view's observations and associate them with the fruits seen so far."""
        if view in self.views:
            raise ValueError(f"view {view!r} was already added to the map")
        self.views[view] = _View(view, None if T_base_cam is None else np.asarray(T_base_cam, float), camera, len(observations))
        self._fruits = None
        placed: list[_Placed] = []
        for obs in observations:
            self.observations.append(obs)
            p = self._place(obs, self.views[view])
            if p is not None:
                p = self._supported(p)
            if p is None:
                self.unplaced.append(obs)
            else:
                placed.append(p)
        self._associate(placed)

    def unmapped_reason(self, obs: FruitObservation) -> str | None:
        """Why ``obs`` cannot be mapped (no 3D point, depth outside the working range), or None."""
        if obs.xyz_base_m is None or not np.all(np.isfinite(np.asarray(obs.xyz_base_m, float))):
            return obs.not_mapped or ("no depth reading in the mask" if obs.depth_m is None else "no camera pose")
        reason = obs.not_mapped or out_of_range_reason(obs.depth_m, self.config.working_range_m)
        roi = self.config.roi_center_m
        if reason is None and roi is not None:
            d = float(np.linalg.norm(np.asarray(obs.xyz_base_m, float) - np.asarray(roi, float)))
            if d > self.config.roi_radius_m:
                reason = f"{d:.2f} m from the plant's centre, outside its region ({self.config.roi_radius_m:.2f} m)"
        return reason

    def _place(self, obs: FruitObservation, view: _View) -> _Placed | None:
        reason = self.unmapped_reason(obs)
        if reason is not None:
            obs.not_mapped = reason
            return None
        surface = np.asarray(obs.xyz_base_m, dtype=float)
        r_prior, r_fall = self._view_radii(obs)
        view_dir = None
        if view.T_base_cam is not None:
            view_dir = _unit(surface - view.T_base_cam[:3, 3])
        center = surface + view_dir * r_fall if view_dir is not None else surface
        pts = _points(obs)
        if len(pts) < MIN_FIT_POINTS:
            return _Placed(obs, center, r_fall, view_dir, fit=f"fewer than {MIN_FIT_POINTS} depth points")
        if view_dir is None:
            return _Placed(obs, center, r_fall, view_dir, fit="no viewing direction")
        sigma = self.config.depth_sigma_m(obs.depth_m)
        if self._near_planar(pts, view_dir, r_prior, sigma):
            return _Placed(obs, center, r_fall, view_dir, fit="near-planar patch")
        fit = fit_sphere(pts, radius_prior=r_prior, prior_weight=self.config.prior_weight, view_dirs=view_dir[None])
        why = self._check_fit(fit, pts, surface, view_dir, r_prior, sigma)
        if why is not None:
            return _Placed(obs, center, r_fall, view_dir, fit=why)
        return _Placed(obs, np.asarray(fit.center, float), float(fit.radius), view_dir, rms_m=float(fit.rms_m))

    def _view_radii(self, obs: FruitObservation) -> tuple[float, float]:
        """One view's radius before its sphere fit, as the fit's prior and as the view's radius where the fit
        is ill-posed or rejected (``MapConfig.radius_prior``): half the width, or :func:`outline_radius`."""
        def bounded(r: float | None) -> float:
            return float(np.clip(DEFAULT_RADIUS_M if r is None else r, *RADIUS_BOUNDS_M))

        half = None if obs.width_m is None or not np.isfinite(obs.width_m) else 0.5 * float(obs.width_m)
        rule = self.config.radius_prior
        fallback = half if rule == "width" else outline_radius(obs, self.config)
        return bounded(fallback if rule == "outline" else half), bounded(fallback)

    def _supported(self, p: _Placed) -> _Placed | None:
        """``p`` when its centre lies within the bound of its own 3D points; else the observation is
        not mapped (its few depth readings lie elsewhere than its surface point: a hole or a mismatch)."""
        pts = _points(p.obs)
        d = float(np.min(np.linalg.norm(pts - p.center, axis=1))) if len(pts) else math.inf
        if d > self.config.bound_m(p.radius, p.obs.depth_m):
            p.obs.not_mapped = f"its depth points lie {d * 100:.1f} cm from the fruit they would make (depth holes or mismatches)"
            return None
        return p

    def _near_planar(self, pts: np.ndarray, view_dir: np.ndarray, r_prior: float, sigma: float) -> bool:
        """Whether a sphere of radius ``r_prior`` over the patch's extent would bulge less than the
        depth noise (its curvature cannot be measured: the fit is ill-posed)."""
        q = pts - pts.mean(axis=0)
        lateral = q - np.outer(q @ view_dir, view_dir)
        a = float(np.percentile(np.linalg.norm(lateral, axis=1), 90))
        a = min(a, r_prior)
        sagitta = r_prior - math.sqrt(max(r_prior * r_prior - a * a, 0.0))
        return sagitta < self.config.min_sagitta_sigmas * sigma

    def _check_fit(self, fit: SphereFit, pts: np.ndarray, surface: np.ndarray, view_dir: np.ndarray, r_prior: float,
                   sigma: float) -> str | None:
        """Why a single observation's sphere fit is rejected (it disagrees with the points), or None."""
        c, r = np.asarray(fit.center, float), float(fit.radius)
        if not (np.all(np.isfinite(c)) and math.isfinite(r)):
            return "fit rejected: not finite"
        if abs(r - r_prior) > self.config.fit_radius_tolerance * r_prior:
            return f"fit rejected: radius {r * 1000:.0f} mm against {r_prior * 1000:.0f} mm from the width"
        if (c - surface) @ view_dir <= 0:
            return "fit rejected: centre in front of the seen surface"
        near = float(np.min(np.linalg.norm(pts - c, axis=1)))
        if near > r + 3 * sigma + 0.005 or np.linalg.norm(c - surface) > r + 3 * sigma + 0.01:
            return "fit rejected: centre farther from the points than the radius"
        if fit.rms_m > 2 * sigma + 0.002:
            return f"fit rejected: residual rms {fit.rms_m * 1000:.1f} mm"
        return None

    def _track_center(self, track: list[_Placed]) -> tuple[np.ndarray, float]:
        w = np.array([max(p.obs.valid_depth_px, 1) for p in track], float)
        c = (np.stack([p.center for p in track]) * w[:, None]).sum(0) / w.sum()
        r = float(np.median([p.radius for p in track]))
        return c, r

    def _associate(self, placed: list[_Placed]) -> None:
        if not placed:
            return
        if not self._tracks:
            self._tracks.extend([[p] for p in placed])
            return
        cfg = self.config
        centers = [self._track_center(t) for t in self._tracks]
        cost = np.full((len(placed), len(centers)), 1e6)
        for i, p in enumerate(placed):
            for j, (c, r) in enumerate(centers):
                d = float(np.linalg.norm(p.center - c))
                gate = cfg.gate_factor * max(r, p.radius) + cfg.gate_abs_m
                if d < gate:
                    cost[i, j] = d
        rows, cols = linear_sum_assignment(cost)
        matched = set()
        for i, j in zip(rows, cols):
            if cost[i, j] < 1e6:
                self._tracks[j].append(placed[i])
                matched.add(i)
        for i, p in enumerate(placed):
            if i not in matched:
                self._tracks.append([p])

    # ------------------------------------------------------------------ fusing
    def fruits(self) -> list[Fruit]:
        """The fused fruits (base frame), ordered by id; cached until the next ``add``."""
        if self._fruits is None:
            fruits = []
            self.dropped: list[Fruit] = []
            for track in self._merged_tracks():
                if len({p.obs.view for p in track}) < self.config.min_views:
                    continue
                f = self._fuse(len(fruits), track)
                if f.n_views == 1 and (
                        (self.config.drop_single_view_slivers and f.outline_radius_m <= RADIUS_BOUNDS_M[0] + 5e-4)
                        or min(v["valid_depth_frac"] for v in f.per_view.values()) < self.config.min_single_view_depth_frac
                        or max(v["score"] for v in f.per_view.values()) < self.config.min_single_view_score):
                    self.dropped.append(f)
                    continue
                fruits.append(f)
            self._fruits = fruits
        return self._fruits

    def _merged_tracks(self) -> list[list[_Placed]]:
        """The tracks, with those that must be one fruit merged (closest pair first, until none is
        closer than ``merge_factor`` times the sum of the radii)."""
        tracks = [list(t) for t in self._tracks]
        while len(tracks) > 1:
            cs = [self._track_center(t) for t in tracks]
            C = np.stack([c for c, _ in cs])
            R = np.array([r for _, r in cs])
            D = np.linalg.norm(C[:, None] - C[None], axis=2)
            lim = self.config.merge_factor * (R[:, None] + R[None])
            np.fill_diagonal(D, np.inf)
            ratio = D / lim
            i, j = np.unravel_index(int(np.argmin(ratio)), ratio.shape)
            if ratio[i, j] >= 1.0:
                break
            tracks[i] = tracks[i] + tracks[j]
            del tracks[j]
        return tracks

    def _fuse(self, fid: int, track: list[_Placed]) -> Fruit:
        cfg = self.config
        clouds = [_points(p.obs) for p in track]
        radii = [p.radius for p in track]
        widths = [float(p.obs.width_m) for p in track if p.obs.width_m is not None and np.isfinite(p.obs.width_m)]
        r_prior = float(np.median(radii))
        dirs = [p.view_dir for p in track if p.view_dir is not None]
        center, radius = self._track_center(track)
        rms = None
        fitted = [p for p in track if p.fit == "fit"]
        if len(track) == 1:
            rms = track[0].rms_m  # the observation's own (checked) fit, or its fallback
        elif sum(len(c) for c in clouds) >= MIN_FIT_POINTS:
            P = np.concatenate(clouds)
            if len(P) > cfg.max_points_per_fit:
                P = P[self._rng.choice(len(P), cfg.max_points_per_fit, replace=False)]
            fit = fit_sphere(P, radius_prior=r_prior, prior_weight=cfg.prior_weight,
                             view_dirs=np.stack(dirs) if dirs else None)
            # keep the fit only when it agrees with the per-view estimates and the points
            tol = cfg.fit_radius_tolerance * r_prior
            if np.linalg.norm(fit.center - center) < 1.5 * r_prior + 0.01 and abs(fit.radius - r_prior) <= tol \
                    and fit.rms_m <= 2 * max(cfg.depth_sigma_m(p.obs.depth_m) for p in track) + 0.003:
                center, radius, rms = fit.center, fit.radius, fit.rms_m
        bounded = self._bounded(center, radius, track, clouds)
        if bounded is None:  # the pooled estimate strays from some observation: the best-supported one's own
            best = max(fitted or track, key=lambda p: max(p.obs.valid_depth_px, 1))
            center, radius, rms = best.center, best.radius, best.rms_m
            bound_note = "best observation (the fused centre strayed from one of them)"
        else:
            bound_note = "within bound"
        dist_obs = min(float(np.min(np.linalg.norm(c - center, axis=1))) for c in clouds if len(c))
        # label probabilities: mean weighted by mask area x detection score
        probs = np.zeros(len(LABELS))
        wsum = 0.0
        for p in track:
            if p.obs.label_probs:
                w = max(float(p.obs.area_px), 1.0) * max(float(p.obs.score), 1e-3)
                probs += w * np.array([float(p.obs.label_probs.get(k, 0.0)) for k in LABELS])
                wsum += w
        if wsum > 0:
            probs /= wsum
            label_probs = {k: float(v) for k, v in zip(LABELS, probs)}
            label = LABELS[int(np.argmax(probs))]
        else:
            label_probs, label = {}, "unknown"
        per_view: dict[str, dict[str, Any]] = {}
        for p in track:
            o = p.obs
            vis = self._visibility(o, center, radius)
            per_view[o.view] = {
                "area_px": float(o.area_px),
                "valid_depth_px": int(o.valid_depth_px),
                "valid_depth_frac": float(o.valid_depth_px / max(o.area_px, 1.0)),
                "score": float(o.score),
                "depth_m": None if o.depth_m is None else float(o.depth_m),
                "visibility": vis,
                "label": o.label,
                "fit": p.fit,
            }
        vis_values = [v["visibility"] for v in per_view.values() if v["visibility"] is not None]
        outline = max(float(radius), self._outline(track))
        grip = grip_radius(clouds, center, radius, cfg) if label == "ripe" and cfg.grip_fit else None
        if grip is None and label == "ripe" and cfg.grip_views_floor and r_prior > float(radius):
            grip = r_prior  # the median of the views' own radii
        surface = self._surface_colour(track, center, radius)
        return Fruit(id=fid, center_base_m=np.asarray(center, float), radius_m=float(radius), label=label,
                     label_probs=label_probs, observations=[p.obs for p in track], per_view=per_view,
                     visibility=float(max(vis_values)) if vis_values else None,
                     width_m=float(np.median(widths)) if widths else None, fit_rms_m=rms, n_fitted=len(fitted),
                     dist_to_points_m=dist_obs, position=bound_note, outline_radius_m=outline, grip_radius_m=grip,
                     best_view=max(per_view, key=lambda k: (per_view[k]["visibility"] or 0.0, per_view[k]["area_px"])),
                     surface_coloured_share=None if surface is None else surface.share,
                     surface_observed_share=None if surface is None else surface.observed_share,
                     surface_shoulders_seen=None if surface is None else surface.shoulders_seen,
                     surface_lower_share=None if surface is None else surface.lower_share)

    def _surface_colour(self, track: list[_Placed], center: np.ndarray, radius: float) -> SurfaceColour | None:
        """The fruit's coloured surface share from its views' colour samples (p2ag.mapping.surface_colour)."""
        looks = []
        for p in track:
            view = self.views.get(p.obs.view)
            if p.obs.colour_sample is not None and view is not None and view.T_base_cam is not None and view.camera is not None:
                looks.append((view.T_base_cam, view.camera, p.obs.colour_sample))
        return surface_coloured_share(center, float(radius), looks) if looks else None

    def _outline(self, track: list[_Placed]) -> float:
        """The fruit's size from its views' outlines: the median of half the widths of the views that show
        its whole outline when there are such views (they measure it), else the largest
        :func:`outline_radius` of its partial views (each of them a floor); 0 without widths."""
        cfg = self.config
        whole = [0.5 * float(p.obs.width_m) for p in track if p.obs.width_m is not None and np.isfinite(p.obs.width_m)
                 and p.obs.edge_free_share is not None and p.obs.edge_free_share >= cfg.complete_edge_share]
        if whole:
            return float(np.median(whole))
        parts = [r for r in (outline_radius(p.obs, cfg) for p in track) if r is not None]
        return float(max(parts)) if parts else 0.0

    def _bounded(self, center: np.ndarray, radius: float, track: list[_Placed], clouds: list[np.ndarray]) -> bool | None:
        """True when ``center`` lies within :meth:`MapConfig.bound_m` of every observation's points, else None."""
        for p, pts in zip(track, clouds):
            if len(pts) and float(np.min(np.linalg.norm(pts - center, axis=1))) > self.config.bound_m(radius, p.obs.depth_m):
                return None
        return True

    def _visibility(self, obs: FruitObservation, center: np.ndarray, radius: float) -> float | None:
        """Seen mask area over the area a fully visible sphere would cover in that view (0..1)."""
        view = self.views.get(obs.view)
        if view is None or view.T_base_cam is None or view.camera is None:
            return None
        T = view.T_base_cam
        c_cam = T[:3, :3].T @ (center - T[:3, 3])
        z = float(c_cam[2])
        if z <= radius:
            return None
        f = 0.5 * (view.camera.fx + view.camera.fy)
        expected = math.pi * (f * radius / z) ** 2
        return float(min(1.0, obs.area_px / max(expected, 1.0)))

    # ------------------------------------------------------------------ output
    def to_json(self) -> dict[str, Any]:
        def vec(a: Any, nd: int = 5) -> list[float] | None:
            return None if a is None else [round(float(x), nd) for x in np.asarray(a).reshape(-1)]

        views = {
            v.name: {"T_base_cam": None if v.T_base_cam is None else [vec(row, 6) for row in v.T_base_cam],
                     "camera": None if v.camera is None else v.camera.to_dict(),
                     "n_observations": v.n_observations}
            for v in self.views.values()
        }
        fruits = []
        for f in self.fruits():
            obs_json = []
            for o in f.observations:
                j = o.to_json()
                j["view"] = o.view
                j["valid_depth_px"] = int(o.valid_depth_px)
                obs_json.append(j)
            fruits.append({
                "id": f.id,
                "center_base_m": vec(f.center_base_m),
                "radius_m": round(f.radius_m, 5),
                "outline_radius_m": None if f.outline_radius_m is None else round(f.outline_radius_m, 5),
                "grip_radius_m": None if f.grip_radius_m is None else round(f.grip_radius_m, 5),
                "surface_coloured_share": None if f.surface_coloured_share is None else round(f.surface_coloured_share, 4),
                "surface_observed_share": None if f.surface_observed_share is None else round(f.surface_observed_share, 3),
                "surface_shoulders_seen": f.surface_shoulders_seen,
                "surface_lower_share": None if f.surface_lower_share is None else round(f.surface_lower_share, 3),
                "dark_px_share": None if f.dark_px_share is None else round(f.dark_px_share, 3),
                "label": f.label,
                "label_probs": {k: round(v, 4) for k, v in f.label_probs.items()},
                "pick_probability": None if f.pick_probability is None else round(float(f.pick_probability), 4),
                "views": f.views,
                "n_views": f.n_views,
                "visibility": None if f.visibility is None else round(f.visibility, 4),
                "width_m": None if f.width_m is None else round(f.width_m, 5),
                "fit_rms_m": None if f.fit_rms_m is None else round(f.fit_rms_m, 6),
                "dist_to_points_m": None if f.dist_to_points_m is None else round(float(f.dist_to_points_m), 5),
                "per_view": f.per_view,
                "observations": obs_json,
            })
        return {"frame": "base", "units": "metres", "labels": list(LABELS), "views": views,
                "n_observations": len(self.observations), "n_unplaced": len(self.unplaced),
                "unplaced": [{"view": o.view, "id": int(o.id), "depth_m": None if o.depth_m is None else round(float(o.depth_m), 4),
                              "not_mapped": o.not_mapped} for o in self.unplaced],
                "fruits": fruits}

    def save(self, path: str | Path) -> None:
        from p2ag.io.atomic import write_json

        write_json(path, self.to_json())

    def draw(self, path: str | Path, highlight_id: int | None = None, title: str = "") -> None:
        """Top view (x-y) and side view (x-z) of the fruits, coloured by label, sized by radius."""
        draw_map(self.fruits(), path, highlight_id=highlight_id, title=title,
                 cameras={k: v.T_base_cam for k, v in self.views.items() if v.T_base_cam is not None})


def _frame(P: np.ndarray, max_span_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Axis limits that frame the plant: the points' extent plus a margin, but never wider than
    ``max_span_m`` around their median (a stray point cannot shrink the plant to a dot)."""
    lo, hi = P.min(0) - 0.03, P.max(0) + 0.03
    med = np.median(P, axis=0)
    lo = np.maximum(lo, med - max_span_m / 2)
    hi = np.minimum(hi, med + max_span_m / 2)
    return lo, hi


LABEL_COLOURS = {"ripe": "#d62728", "half_ripe": "#ff7f0e", "unripe": "#2ca02c", "rotten": "#8c564b", "unknown": "#7f7f7f"}


def draw_map(fruits: Iterable[Fruit], path: str | Path, highlight_id: int | None = None, title: str = "",
             cameras: dict[str, np.ndarray] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from p2ag.io.atomic import atomic_path

    fruits = list(fruits)
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    for ax, (i, j), name in ((axes[0], (0, 1), "top view (x-y)"), (axes[1], (0, 2), "side view (x-z)")):
        pts = []
        for f in fruits:
            c = f.center_base_m
            ax.add_patch(Circle((c[i], c[j]), f.radius_m, color=LABEL_COLOURS.get(f.label, "#7f7f7f"), alpha=0.75,
                                ec="k" if f.id == highlight_id else "none", lw=2.5 if f.id == highlight_id else 0))
            txt = f"{f.id}" if f.pick_probability is None else f"{f.id}:{f.pick_probability:.2f}"
            ax.text(c[i], c[j], txt, fontsize=7, ha="center", va="center")
            pts.append([c[i] - f.radius_m, c[j] - f.radius_m])
            pts.append([c[i] + f.radius_m, c[j] + f.radius_m])
        for cname, T in (cameras or {}).items():
            p = T[:3, 3]
            ax.plot(p[i], p[j], "b^", ms=6)
            ax.text(p[i], p[j], cname, fontsize=7, color="b")
            pts.append([p[i], p[j]])
        if pts:
            lo, hi = _frame(np.array(pts))
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
        ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=k) for k, c in LABEL_COLOURS.items()]
    axes[1].legend(handles=handles, fontsize=7, loc="best")
    fig.suptitle(title or f"semantic map: {len(fruits)} fruits (size = fitted radius)")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
