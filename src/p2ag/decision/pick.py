"""The pick model: logistic regression over per-fruit features, saved as a small JSON file.

Two feature sets:

- ``paper``: exactly the paper's parameters: depth (m, from the camera of the fruit's reference
  view), width in the base frame (m) and segmentation area (pixels). The reference view is
  ``centre`` when the fruit was seen there, else the view where its mask was largest.
- ``extended``: the paper's three plus what the map knows: ripeness probability, fitted
  radius, visibility (seen area over a full disc's), approach clearance of the best grasp, the
  margin to the arm's reach limit, and ``margin_m``: the smallest of clearance, reach margin and
  the radius's margin to what the gripper can hold (all three must be positive to pick, a
  conjunction a linear model cannot form from the parts alone).

As in the paper's pipeline the classifier comes first: only fruits whose fused label is
``ripe`` are candidates (``ripe_gate``); the others get probability 0. The best fruit is the one
with the highest pick probability; below ``threshold`` the answer is "no pick".

A wrong pick (a half-ripe fruit, or grabbing at nothing) costs more than a missed one, so a fruit
labelled ripe must also pass the :class:`PickGate` before the model scores it: its ripeness over
*every* view that saw it (the fused probability and the least ripe view's), its support (seen in
two views, or in one with a confident, well-measured mask: stereo holes fused into a "fruit" are
seen once, with little depth) and a size the gripper holds. The gate's values were chosen on
tuning plants so that no wrong pick got through (src/p2ag/models/pick_MODEL_CARD.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from p2ag.decision.grasp import GraspCandidate, GraspPlanner
from p2ag.decision.order import COMFORT_M, Crowding, crowded_fruit, first_pick, frees
from p2ag.errors import InputError
from p2ag.io.jsonfile import read_json
from p2ag.models import MODELS_DIR
from p2ag.types import Fruit, HarvestPlan

PAPER_FEATURES: tuple[str, ...] = ("depth_m", "width_m", "area_px")
EXTENDED_FEATURES: tuple[str, ...] = PAPER_FEATURES + ("p_ripe", "radius_m", "visibility", "clearance_m", "reach_margin_m", "margin_m")
GRASP_RADIUS_RANGE_M = (0.0125, 0.05)  # fruit radii the two-finger gripper holds
ALL_FEATURES = EXTENDED_FEATURES
MODEL_FORMAT = "p2ag-pick-model/1"

DEFAULT_MODEL_NAMES = {"paper": "pick_paper.json", "extended": "pick_extended.json"}


def reference_observation(fruit: Fruit):
    obs = fruit.observations
    if not obs:
        return None
    centre = [o for o in obs if o.view == "centre"]
    if centre:
        return max(centre, key=lambda o: o.area_px)
    return max(obs, key=lambda o: o.area_px)


def fruit_features(fruit: Fruit, grasp: GraspCandidate | None, planner: GraspPlanner) -> dict[str, float]:
    """Every feature of :data:`ALL_FEATURES` for one fruit (NaN-free: missing values get neutral fill)."""
    ref = reference_observation(fruit)
    depth = float(ref.depth_m) if ref is not None and ref.depth_m is not None else 1.0
    width = fruit.width_m
    if width is None and ref is not None and ref.width_m is not None:
        width = ref.width_m
    width = float(width) if width is not None else 2 * fruit.radius_m
    area = float(ref.area_px) if ref is not None else 0.0
    vis = fruit.visibility
    shoulder = np.asarray(planner.config.shoulder_base_m)
    dist = float(np.linalg.norm(np.asarray(fruit.center_base_m) - shoulder))
    margin = min(planner.config.reach_max_m - dist, dist - planner.config.reach_min_m)
    clearance = float(grasp.clearance_m) if grasp is not None else -0.05
    out = {
        "depth_m": depth,
        "width_m": width,
        "area_px": area,
        "p_ripe": float(fruit.label_probs.get("ripe", 0.0)),
        "radius_m": float(fruit.radius_m),
        "visibility": float(vis) if vis is not None else 0.5,
        "clearance_m": float(np.clip(clearance, -0.1, 0.1)),
        "reach_margin_m": float(np.clip(margin, -0.3, 0.3)),
        # what the gripper's range is checked against (``margin_m``): the radius across where it was measured
        "grip_radius_m": fruit.holding_radius_m,
    }
    return derive_features(out)


def derive_features(row: dict[str, float]) -> dict[str, float]:
    """Add the features computed from others (``margin_m``) when missing; returns ``row``."""
    if "margin_m" not in row:
        lo, hi = GRASP_RADIUS_RANGE_M
        r = row.get("grip_radius_m", row["radius_m"])  # rows recorded before 2026-12-24 have no grip radius
        row["margin_m"] = float(min(row["clearance_m"], row["reach_margin_m"], r - lo, hi - r))
    return row


@dataclass(frozen=True)
class PickGate:
    """What a fruit labelled ripe must show before it may be picked (every check must hold)."""

    min_p_ripe: float = 0.60  # fused ripe probability (area x score weighted over the views)
    min_view_p_ripe: float = 0.15  # the least ripe view's probability (0.20 before 2026-12-22)
    min_views: int = 2  # seen in this many views, or in one view with:
    single_view_min_score: float = 0.9  # a confident detection
    single_view_min_depth_frac: float = 0.8  # and valid depth over most of its mask
    radius_range_m: tuple[float, float] = GRASP_RADIUS_RANGE_M  # what the gripper holds
    #: views that saw less of the fruit than this (the map's per-view visibility: mask area over the fruit's disc)
    #: are left out of the least ripe view's check, as the confirming look does with its close-up (the part a
    #: sliver shows may be the shoulders, the last part to colour); when no view is left, every view counts.
    #: 0: every view counts
    min_view_visibility: float = 0.0
    #: views whose mask comes closer than this many pixels to the image's edge (FruitObservation.border_px) are
    #: left out of the least ripe view's check: the image cuts such a fruit off, and the part left in it may be
    #: the shoulders, the last part to colour; when no view is left, every view counts. 0: every view counts
    min_view_border_px: float = 0.0
    #: the share of red-to-orange pixels over the views' masks (FruitObservation.coloured_px_share, weighted by
    #: mask area) a fruit labelled ripe must show: the classifier's features can call a fruit ripe whose skin is
    #: mostly green (on tuning plants a half-ripe fruit of coloured share 0.54, 0.21-0.47 of its pixels red in every
    #: view, was picked); views without the share do not count, and without any the check is skipped. 0: off
    min_coloured_px_share: float = 0.5
    #: the share of its surface that shows colour (Fruit.surface_coloured_share: its views' pixels laid onto its
    #: sphere, in bands about the vertical; p2ag.mapping.surface_colour) a fruit labelled ripe must show, the
    #: rule its class is cut on (Laboro: ripe at 0.90); without it the check is skipped. 0: off. 0.88 chosen on tuning
    #: plants (docs/RESULTS.md, sections "Map: the coloured share of a fruit's surface from its views (first looks,
    #: tuning plants)" and "Harvest: the gate's check of the fruit's surface, its shoulders seen (tuning plants)")
    min_surface_coloured_share: float = 0.88
    #: a fruit labelled ripe must have had its shoulders seen (Fruit.surface_shoulders_seen: the top band round
    #: the calyx, the last part to colour; a view from below shows a half-ripe fruit's red lower part only); the
    #: targeted look then looks from above. 0: off, 1: on (a number, as every key of the gate)
    require_shoulders_seen: float = 1.0
    #: a fruit labelled ripe that the classifier's checks above (min_p_ripe, min_view_p_ripe) stop passes them when
    #: at least this share of its surface shows colour with its shoulders seen (Fruit.surface_coloured_share,
    #: Fruit.surface_shoulders_seen): one view that doubts a fruit whose every side seen is red is the view's
    #: error (a shadow, a leaf's edge in its mask); the checks after them still apply. 0: off. 0.96: on the first looks
    #: of tuning plants no half-ripe fruit the checks stopped measured over 0.94 with its shoulders seen
    surface_rescue_share: float = 0.96
    #: the rescue above vouches only for a fruit whose fused rotten probability is under this: a coloured surface says
    #: nothing against rot (a rotten fruit is red between its patches; on tuning plant 390 the classifier gave one
    #: 0.54 ripe / 0.45 rotten, the rescue passed it and it was picked). 1: no limit. 0.10: no ripe fruit labelled
    #: ripe on the first looks of tuning plants 350..449 and 2250..2299 had over 0.072
    surface_rescue_max_p_rotten: float = 0.10
    #: the share of dark skin pixels (Fruit.dark_px_share, the median over its views: rot's brown patches;
    #: p2ag.classification.features.dark_skin_share) over which a fruit labelled ripe is refused: a rotten fruit
    #: is as red as a ripe one between its patches, and the classifier can call it ripe. Without it the check is
    #: skipped. 1: off, the default: at 0.12 (chosen on first looks of tuning plants) and at 0.15 it stopped no wrong
    #: pick in the whole loop of tuning or held-out plants (the rot guard above stopped the rotten ones on tuning
    #: plants) and cost ripe fruit on held-out ones (docs/RESULTS.md, section "Harvest: rotten fruit labelled ripe,
    #: the gate's dark-patch check"); a grower whose rot shows as dark patches may set it (0.15)
    max_dark_px_share: float = 1.0
    #: a fruit labelled ripe whose shoulders no view saw still passes the shoulders rule (require_shoulders_seen)
    #: when the lower bound of its surface share (Fruit.surface_lower_share: the bands above the highest seen one
    #: taken green) is at least this: seen red up to the band under the shoulders, it would be at least 0.90
    #: coloured (the ripe cut) whatever its shoulders show, if the map read those bands right. Over 1: off, the
    #: default: at 0.90 it gained ripe fruit on tuning plants but made 2 more wrong picks (stereo depth, plant 284),
    #: and a half-ripe fruit 0.899 coloured of a crowded plant reached 0.900 (docs/RESULTS.md, section "Harvest: ripe
    #: fruit whose shoulders no view saw, the surface share's lower bound")
    shoulders_lower_share: float = 2.0

    def reason(self, fruit: Fruit) -> str | None:
        """Why ``fruit`` may not be picked (``below_ripeness_gate``, ``too_little_support``,
        ``not_graspable``), or None."""
        per_view = fruit.per_view
        judged = [o for o in fruit.observations if o.label_probs]
        if self.min_view_visibility > 0:
            seen = [o for o in judged if (per_view.get(o.view, {}).get("visibility") or 0.0) >= self.min_view_visibility]
            judged = seen or judged
        if self.min_view_border_px > 0:
            whole = [o for o in judged if o.border_px is None or o.border_px >= self.min_view_border_px]
            judged = whole or judged
        probs = [float(o.label_probs.get("ripe", 0.0)) for o in judged]
        if float(fruit.label_probs.get("ripe", 0.0)) < self.min_p_ripe or (probs and min(probs) < self.min_view_p_ripe):
            vouched = (self.surface_rescue_share > 0 and fruit.surface_shoulders_seen is True
                       and fruit.surface_coloured_share is not None and fruit.surface_coloured_share >= self.surface_rescue_share
                       and float(fruit.label_probs.get("rotten", 0.0)) < self.surface_rescue_max_p_rotten)
            if not vouched:
                return "below_ripeness_gate"
        red = fruit.coloured_px_share if self.min_coloured_px_share > 0 else None
        if red is not None and red < self.min_coloured_px_share:
            return "below_ripeness_gate"
        surface = fruit.surface_coloured_share if self.min_surface_coloured_share > 0 else None
        if surface is not None and surface < self.min_surface_coloured_share:
            return "below_ripeness_gate"
        if self.wants_shoulders(fruit):
            return "below_ripeness_gate"
        dark = fruit.dark_px_share if self.max_dark_px_share < 1 else None
        if dark is not None and dark > self.max_dark_px_share:
            return "below_ripeness_gate"
        n_views = fruit.n_views
        if n_views < self.min_views:
            views = list(per_view.values())
            ok = bool(views) and all(v["score"] >= self.single_view_min_score and v["valid_depth_frac"] >= self.single_view_min_depth_frac
                                     for v in views)
            if not ok:
                return "too_little_support"
        lo, hi = self.radius_range_m
        # the fit's radius (across, Fruit.grip_radius_m, where the spheroid fit measured it), not the outline's
        # (Fruit.outline_radius_m): on tuning plants the outline passed ripe fruit under the gripper's smallest
        # radius (1.07-1.23 cm measured 1.26-1.57 cm; docs/RESULTS.md, section "Harvest: partly hidden fruit
        # measured by their outline (issues 19 and 22)")
        if not (lo <= fruit.holding_radius_m <= hi):
            return "not_graspable"
        return None

    def wants_shoulders(self, fruit: Fruit) -> bool:
        """Whether the gate stops ``fruit`` for want of a view of its shoulders (``require_shoulders_seen`` on, the
        map measured its surface without seeing them, and the share's lower bound is under ``shoulders_lower_share``)."""
        if not (self.require_shoulders_seen and fruit.surface_shoulders_seen is False):
            return False
        lower = fruit.surface_lower_share
        return not (lower is not None and lower >= self.shoulders_lower_share - 1e-9)

    def to_json(self) -> dict[str, Any]:
        return {"min_p_ripe": self.min_p_ripe, "min_view_p_ripe": self.min_view_p_ripe, "min_views": self.min_views,
                "single_view_min_score": self.single_view_min_score,
                "single_view_min_depth_frac": self.single_view_min_depth_frac, "radius_range_m": list(self.radius_range_m),
                "min_view_visibility": self.min_view_visibility, "min_view_border_px": self.min_view_border_px,
                "min_coloured_px_share": self.min_coloured_px_share,
                "min_surface_coloured_share": self.min_surface_coloured_share,
                "require_shoulders_seen": self.require_shoulders_seen, "surface_rescue_share": self.surface_rescue_share,
                "surface_rescue_max_p_rotten": self.surface_rescue_max_p_rotten, "max_dark_px_share": self.max_dark_px_share,
                "shoulders_lower_share": self.shoulders_lower_share}

    @classmethod
    def from_json(cls, data: Any) -> "PickGate":
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise ValueError("gate must be an object")
        unknown = sorted(set(data) - set(cls().to_json()))
        if unknown:
            raise ValueError(f"gate has unknown key(s) {unknown}")
        vals = dict(data)
        if "radius_range_m" in vals:
            r = vals["radius_range_m"]
            if not (isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) for x in r)):
                raise ValueError("gate.radius_range_m must be two numbers")
            vals["radius_range_m"] = (float(r[0]), float(r[1]))
        for k, v in vals.items():
            if k != "radius_range_m" and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                raise ValueError(f"gate.{k} must be a number")
        if "min_views" in vals:
            vals["min_views"] = int(vals["min_views"])
        return cls(**vals)


@dataclass
class PickModel:
    """Standardised logistic regression: p = sigmoid(w . (x - mean) / scale + b)."""

    name: str
    features: tuple[str, ...]
    coef: np.ndarray
    intercept: float
    mean: np.ndarray
    scale: np.ndarray
    threshold: float = 0.5
    ripe_gate: bool = True
    metadata: dict[str, Any] = field(default_factory=dict)
    gate: PickGate = field(default_factory=PickGate)

    def __post_init__(self) -> None:
        n = len(self.features)
        self.coef = np.asarray(self.coef, float).reshape(-1)
        self.mean = np.asarray(self.mean, float).reshape(-1)
        self.scale = np.asarray(self.scale, float).reshape(-1)
        for arr, nm in ((self.coef, "coef"), (self.mean, "mean"), (self.scale, "scale")):
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{nm} must hold {n} finite numbers")
        if np.any(self.scale <= 0):
            raise ValueError("scale must be positive")
        if not (math.isfinite(float(self.intercept)) and math.isfinite(float(self.threshold))):
            raise ValueError("intercept and threshold must be finite numbers")
        unknown = [f for f in self.features if f not in ALL_FEATURES]
        if unknown:
            raise ValueError(f"unknown feature(s): {', '.join(unknown)}")

    # -------------------------------------------------------------- inference
    def matrix(self, rows: Sequence[Mapping[str, float]]) -> np.ndarray:
        rows = [derive_features(dict(r)) for r in rows]
        return np.array([[float(r[f]) for f in self.features] for r in rows], float).reshape(len(rows), len(self.features))

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, float).reshape(-1, len(self.features))
        z = ((X - self.mean) / self.scale) @ self.coef + self.intercept
        return 1.0 / (1.0 + np.exp(-np.clip(z, -40, 40)))

    def score_rows(self, rows: Sequence[Mapping[str, float]], labels: Sequence[str]) -> np.ndarray:
        if not rows:
            return np.zeros(0)
        p = self.predict_proba(self.matrix(rows))
        if self.ripe_gate:
            p = p * np.array([lab == "ripe" for lab in labels], float)
        return p

    # -------------------------------------------------------------- training
    @classmethod
    def fit(cls, name: str, features: Sequence[str], rows: Sequence[Mapping[str, float]], y: Sequence[int],
            C: float = 10.0, threshold: float = 0.5, ripe_gate: bool = True, metadata: dict | None = None) -> "PickModel":
        from sklearn.linear_model import LogisticRegression

        features = tuple(features)
        X = np.array([[float(derive_features(dict(r))[f]) for f in features] for r in rows], float)
        y = np.asarray(y, int)
        if len(X) == 0 or len(set(y.tolist())) < 2:
            raise InputError(f"pick model '{name}' needs training examples of both classes, got {len(X)} rows, classes {sorted(set(y.tolist()))}")
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        scale[scale < 1e-9] = 1.0
        lr = LogisticRegression(C=C, max_iter=2000, class_weight="balanced")
        lr.fit((X - mean) / scale, y)
        return cls(name=name, features=features, coef=lr.coef_[0], intercept=float(lr.intercept_[0]), mean=mean,
                   scale=scale, threshold=threshold, ripe_gate=ripe_gate, metadata=dict(metadata or {}))

    # -------------------------------------------------------------- files
    def to_json(self) -> dict[str, Any]:
        return {"format": MODEL_FORMAT, "name": self.name, "features": list(self.features),
                "coef": [float(x) for x in self.coef], "intercept": float(self.intercept),
                "mean": [float(x) for x in self.mean], "scale": [float(x) for x in self.scale],
                "threshold": float(self.threshold), "ripe_gate": bool(self.ripe_gate), "gate": self.gate.to_json(),
                "metadata": self.metadata}

    def save(self, path: str | Path) -> None:
        from p2ag.io.atomic import write_json

        write_json(path, self.to_json())

    @classmethod
    def from_json(cls, data: Any, source: str = "pick model") -> "PickModel":
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise InputError(f"not a pick model (expected format {MODEL_FORMAT!r})", source)
        try:
            feats = data["features"]
            if not isinstance(feats, list) or not all(isinstance(f, str) for f in feats):
                raise ValueError("features must be a list of names")
            for key in ("coef", "mean", "scale"):
                if key not in data:
                    raise KeyError(key)
                if not isinstance(data.get(key), list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data[key]):
                    raise ValueError(f"{key} must be a list of numbers")
            for key in ("intercept", "threshold"):
                if key in data and (isinstance(data[key], bool) or not isinstance(data[key], (int, float))):
                    raise ValueError(f"{key} must be a number")
            if not isinstance(data.get("metadata", {}) or {}, dict):
                raise ValueError("metadata must be an object")
            thr = float(data.get("threshold", 0.5))
            if not 0.0 <= thr <= 1.0:
                raise ValueError("threshold must lie in [0, 1]")
            return cls(name=str(data["name"]), features=tuple(feats), coef=data["coef"], intercept=float(data["intercept"]),
                       mean=data["mean"], scale=data["scale"], threshold=thr, ripe_gate=bool(data.get("ripe_gate", True)),
                       metadata=dict(data.get("metadata") or {}), gate=PickGate.from_json(data.get("gate")))
        except KeyError as exc:
            raise InputError(f"pick model lacks field {exc.args[0]!r}", source) from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"invalid pick model: {exc}", source) from None

    @classmethod
    def load(cls, path: str | Path | None = None, kind: str = "extended") -> "PickModel":
        """Load ``path``, or the shipped model of ``kind`` ('extended' default, 'paper')."""
        if path is None:
            if kind not in DEFAULT_MODEL_NAMES:
                raise InputError(f"unknown pick model kind {kind!r} (choose paper or extended)")
            path = MODELS_DIR / DEFAULT_MODEL_NAMES[kind]
        path = Path(path)
        data = read_json(path, missing="pick model file not found")
        return cls.from_json(data, str(path))


def default_pick_model(kind: str | None = None) -> PickModel:
    """The shipped model of ``kind`` ('paper' | 'extended'); with ``kind`` None, the one that
    ``p2ag train pick`` found better on held-out plants (its metadata's ``default``). Falls
    back to a hand-set prior when no model is shipped."""
    if kind is not None:
        path = MODELS_DIR / DEFAULT_MODEL_NAMES.get(kind, "")
        if kind not in DEFAULT_MODEL_NAMES:
            raise InputError(f"unknown pick model kind {kind!r} (choose paper or extended)")
        return PickModel.load(path) if path.is_file() else fallback_model(kind)
    loaded = {k: PickModel.load(MODELS_DIR / n) for k, n in DEFAULT_MODEL_NAMES.items() if (MODELS_DIR / n).is_file()}
    if not loaded:
        return fallback_model("extended")
    named = [m.metadata.get("default") for m in loaded.values() if m.metadata.get("default") in loaded]
    return loaded[named[0]] if named else loaded.get("extended", next(iter(loaded.values())))


def resolve_pick_model(choice: str | None) -> PickModel:
    """A ``--pick-model`` option: ``default`` (or None), ``paper``, ``extended``, or a model file."""
    if choice in (None, "", "default"):
        return default_pick_model()
    if choice in DEFAULT_MODEL_NAMES:
        return default_pick_model(choice)
    return PickModel.load(Path(choice))


def fallback_model(kind: str = "extended") -> PickModel:
    """A hand-set prior (used only when the shipped JSON is missing): near, wide, clear fruit."""
    feats = PAPER_FEATURES if kind == "paper" else EXTENDED_FEATURES
    coef = {"depth_m": -1.0, "width_m": 0.5, "area_px": 0.5, "p_ripe": 1.0, "radius_m": 0.3, "visibility": 0.5,
            "clearance_m": 2.0, "reach_margin_m": 2.0, "margin_m": 2.0}
    mean = {"depth_m": 0.45, "width_m": 0.055, "area_px": 3000, "p_ripe": 0.6, "radius_m": 0.028, "visibility": 0.6,
            "clearance_m": 0.0, "reach_margin_m": 0.0, "margin_m": 0.0}
    scale = {"depth_m": 0.1, "width_m": 0.01, "area_px": 1500, "p_ripe": 0.2, "radius_m": 0.005, "visibility": 0.2,
             "clearance_m": 0.01, "reach_margin_m": 0.03, "margin_m": 0.01}
    return PickModel(f"{kind}-fallback", feats, [coef[f] for f in feats], 1.0, [mean[f] for f in feats],
                     [scale[f] for f in feats], metadata={"note": "hand-set fallback; train with `p2ag train pick`"})


@dataclass
class Decision:
    plan: HarvestPlan
    probabilities: dict[int, float]
    features: dict[int, dict[str, float]]
    grasps: dict[int, GraspCandidate | None]
    blocked: set[int] = field(default_factory=set)  # fruit whose best approach is not clear (``min_clearance_m``)
    gated: dict[int, str] = field(default_factory=dict)  # fruit labelled ripe that the PickGate stopped, and why
    crowded: dict[int, Crowding] = field(default_factory=dict)  # candidates with less than 1 cm to spare (p2ag.decision.order)


def decide(fruits: Sequence[Fruit], model: PickModel, planner: GraspPlanner,
           view_positions: Mapping[str, np.ndarray] | None = None, threshold: float | None = None,
           exclude: set[int] | None = None, min_clearance_m: float | None = None,
           crowded_first: bool = True) -> Decision:
    """Score every fruit, set ``Fruit.pick_probability``, and plan the best one (or "no pick").

    With ``min_clearance_m``, a fruit whose best approach corridor has less clearance (another
    fruit in the way) is not picked now: picking its neighbours first may free it, where pushing
    through would knock them off. With ``crowded_first``, among the fruit over the threshold one
    in the way of a crowded candidate goes first (:mod:`p2ag.decision.order`)."""
    thr = model.threshold if threshold is None else float(threshold)
    exclude = exclude or set()
    feats: dict[int, dict[str, float]] = {}
    grasps: dict[int, GraspCandidate | None] = {}
    ranked: dict[int, list[GraspCandidate]] = {}
    gated: dict[int, str] = {}
    for f in fruits:
        if model.ripe_gate and f.label == "ripe":
            why = model.gate.reason(f)
            if why is not None:
                gated[f.id] = why
        # with the ripeness gate a fruit not labelled ripe (or stopped by the gate) scores 0 whatever its approach
        if not model.ripe_gate or (f.label == "ripe" and f.id not in gated):
            ranked[f.id] = planner.ranked(f, fruits, view_positions)
        g = ranked[f.id][0] if ranked.get(f.id) else None
        grasps[f.id] = g
        feats[f.id] = fruit_features(f, g, planner)
    probs_arr = model.score_rows([feats[f.id] for f in fruits], [f.label for f in fruits])
    probs: dict[int, float] = {}
    blocked = {f.id for f in fruits if min_clearance_m is not None and grasps[f.id] is not None
               and grasps[f.id].clearance_m < min_clearance_m}
    for f, p in zip(fruits, probs_arr):
        g = grasps[f.id]
        if g is None or not g.reachable or f.id in exclude or f.id in blocked or f.id in gated:
            p = 0.0  # no reachable (or clear) approach: the arm does not try, whatever the model says
        f.pick_probability = float(p)
        probs[f.id] = float(p)
    if not fruits:
        return Decision(HarvestPlan(None, 0.0, reason="no fruit in the map"), probs, feats, grasps, blocked, gated)
    still = {k: v for k, v in ranked.items() if k not in exclude and (not model.ripe_gate or k not in gated)}
    crowded = crowded_fruit(fruits, still, planner, {k for k, p in probs.items() if p >= thr and p > 0.0}, COMFORT_M) \
        if crowded_first else {}
    best = max(fruits, key=lambda f: probs[f.id])
    if probs[best.id] < thr:
        n_ripe = sum(f.label == "ripe" for f in fruits)
        why = "no fruit is ripe" if n_ripe == 0 else f"best pick probability {probs[best.id]:.2f} < threshold {thr:.2f}"
        if n_ripe and blocked and all(f.id in blocked or f.id in exclude or f.id in gated for f in fruits if f.label == "ripe"):
            why = "every fruit labelled ripe is blocked by other fruit, was given up or did not pass the pick gate"
        elif n_ripe and all(f.id in gated for f in fruits if f.label == "ripe"):
            why = "no fruit labelled ripe passes the pick gate (" + ", ".join(sorted(set(gated.values()))) + ")"
        return Decision(HarvestPlan(None, probs[best.id], reason=why), probs, feats, grasps, blocked, gated, crowded)
    best = first_pick(fruits, probs, thr, crowded) or best
    freed = frees(best.id, crowded)
    reason = f"highest pick probability ({model.name})" if not freed else \
        f"in the way of fruit {', '.join(map(str, freed))}, so first (pick probability {probs[best.id]:.2f}, {model.name})"
    plan = planner.plan(best, probs[best.id], fruits, view_positions, reason=reason, grasp=grasps[best.id])
    return Decision(plan, probs, feats, grasps, blocked, gated, crowded)


def binary_metrics(y_true: Sequence[int], y_pred: Sequence[int]) -> dict[str, float]:
    yt = np.asarray(y_true, bool)
    yp = np.asarray(y_pred, bool)
    tp = int((yt & yp).sum())
    fp = int((~yt & yp).sum())
    fn = int((yt & ~yp).sum())
    n = len(yt)
    return {"n": n, "accuracy": float((yt == yp).mean()) if n else None,
            "precision": tp / (tp + fp) if tp + fp else None, "recall": tp / (tp + fn) if tp + fn else None}
