"""The semantic map of one plant: every observation from every view, fused into fruits.

Flow: ``SemanticMap.add(view, observations, T_base_cam, camera)`` once per viewpoint (any order,
any number of views), then ``fruits()``. Each observation gets its own centre estimate first (a
sphere fitted to its masked depth points with half its measured width as radius prior, or the
surface point pushed back along the viewing ray), then observations of a new view are
associated with the existing tracks one-to-one by the Hungarian method, gated on the distance
between centres relative to the fruit's size. A track's fruit is a sphere fitted to the pooled
points of all its observations; its label probabilities are the area-weighted mean of its
observations'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from p2ag import LABELS
from p2ag.mapping.sphere import RADIUS_BOUNDS_M, fit_sphere
from p2ag.types import CameraIntrinsics, Fruit, FruitObservation

DEFAULT_RADIUS_M = 0.03
MIN_FIT_POINTS = 12


@dataclass
class _Placed:
    """An observation with its own estimate of the fruit centre and radius (base frame)."""

    obs: FruitObservation
    center: np.ndarray
    radius: float
    view_dir: np.ndarray | None  # unit, camera -> fruit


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


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


class SemanticMap:
    """Observations of one plant from several views, and the fruits they fuse into."""

    def __init__(self, config: MapConfig | None = None, seed: int = 0):
        self.config = config or MapConfig()
        self.views: dict[str, _View] = {}
        self.observations: list[FruitObservation] = []  # every observation ever added
        self.unplaced: list[FruitObservation] = []  # no depth: recorded, not fused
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
            if p is None:
                self.unplaced.append(obs)
            else:
                placed.append(p)
        self._associate(placed)

    def _place(self, obs: FruitObservation, view: _View) -> _Placed | None:
        if obs.xyz_base_m is None:
            return None
        surface = np.asarray(obs.xyz_base_m, dtype=float)
        r_prior = DEFAULT_RADIUS_M if obs.width_m is None or not np.isfinite(obs.width_m) else 0.5 * float(obs.width_m)
        r_prior = float(np.clip(r_prior, *RADIUS_BOUNDS_M))
        view_dir = None
        if view.T_base_cam is not None:
            view_dir = _unit(surface - view.T_base_cam[:3, 3])
        pts = obs.points_base_m
        if pts is not None and len(pts) >= MIN_FIT_POINTS:
            fit = fit_sphere(pts, radius_prior=r_prior, prior_weight=self.config.prior_weight,
                             view_dirs=None if view_dir is None else view_dir[None])
            center, radius = fit.center, fit.radius
            if view_dir is not None and (center - surface) @ view_dir < 0:  # fit in front of the surface: distrust
                center, radius = surface + view_dir * r_prior, r_prior
        elif view_dir is not None:
            center, radius = surface + view_dir * r_prior, r_prior
        else:
            center, radius = surface, r_prior
        return _Placed(obs, np.asarray(center, float), float(radius), view_dir)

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
            for track in self._tracks:
                if len({p.obs.view for p in track}) < self.config.min_views:
                    continue
                f = self._fuse(len(fruits), track)
                if self.config.drop_single_view_slivers and f.extras["n_views"] == 1 and f.radius_m <= RADIUS_BOUNDS_M[0] + 5e-4:
                    self.dropped.append(f)
                    continue
                fruits.append(f)
            self._fruits = fruits
        return self._fruits

    def _fuse(self, fid: int, track: list[_Placed]) -> Fruit:
        cfg = self.config
        clouds = [np.asarray(p.obs.points_base_m, float) for p in track if p.obs.points_base_m is not None and len(p.obs.points_base_m) > 0]
        radii = [p.radius for p in track]
        widths = [float(p.obs.width_m) for p in track if p.obs.width_m is not None and np.isfinite(p.obs.width_m)]
        r_prior = float(np.median(radii))
        dirs = [p.view_dir for p in track if p.view_dir is not None]
        center, radius = self._track_center(track)
        rms = None
        if clouds and sum(len(c) for c in clouds) >= MIN_FIT_POINTS:
            P = np.concatenate(clouds)
            if len(P) > cfg.max_points_per_fit:
                P = P[self._rng.choice(len(P), cfg.max_points_per_fit, replace=False)]
            fit = fit_sphere(P, radius_prior=r_prior, prior_weight=cfg.prior_weight,
                             view_dirs=np.stack(dirs) if dirs else None)
            # keep the fit only when it agrees with the per-view estimates
            if np.linalg.norm(fit.center - center) < 1.5 * r_prior + 0.01:
                center, radius, rms = fit.center, fit.radius, fit.rms_m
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
            }
        vis_values = [v["visibility"] for v in per_view.values() if v["visibility"] is not None]
        extras = {
            "n_views": len(per_view),
            "per_view": per_view,
            "visibility": float(max(vis_values)) if vis_values else None,
            "width_m": float(np.median(widths)) if widths else None,
            "fit_rms_m": rms,
            "best_view": max(per_view, key=lambda k: (per_view[k]["visibility"] or 0.0, per_view[k]["area_px"])),
        }
        return Fruit(id=fid, center_base_m=np.asarray(center, float), radius_m=float(radius), label=label,
                     label_probs=label_probs, observations=[p.obs for p in track], extras=extras)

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
                "label": f.label,
                "label_probs": {k: round(v, 4) for k, v in f.label_probs.items()},
                "pick_probability": None if f.pick_probability is None else round(float(f.pick_probability), 4),
                "views": f.views,
                "n_views": f.extras.get("n_views"),
                "visibility": None if f.extras.get("visibility") is None else round(f.extras["visibility"], 4),
                "width_m": None if f.extras.get("width_m") is None else round(f.extras["width_m"], 5),
                "fit_rms_m": None if f.extras.get("fit_rms_m") is None else round(f.extras["fit_rms_m"], 6),
                "per_view": f.extras.get("per_view"),
                "observations": obs_json,
            })
        return {"frame": "base", "units": "metres", "labels": list(LABELS), "views": views,
                "n_observations": len(self.observations), "n_unplaced": len(self.unplaced), "fruits": fruits}

    def save(self, path: str | Path) -> None:
        from p2ag.io.atomic import write_json

        write_json(path, self.to_json())

    def draw(self, path: str | Path, highlight_id: int | None = None, title: str = "") -> None:
        """Top view (x-y) and side view (x-z) of the fruits, coloured by label, sized by radius."""
        draw_map(self.fruits(), path, highlight_id=highlight_id, title=title,
                 cameras={k: v.T_base_cam for k, v in self.views.items() if v.T_base_cam is not None})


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
            P = np.array(pts)
            lo, hi = P.min(0) - 0.03, P.max(0) + 0.03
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
