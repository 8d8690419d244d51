"""Grasp planning: the paper's horizontal approach, as poses in the base frame.

The paper moves the gripper toward the fruit by ``(y or x) * factor + w_f / 2`` with
``factor_x = sin(angle)``, ``factor_y = cos(angle)`` (``angle`` the difference in orientation
between the robot and the fruit), z normal to the ground: the grasp centre is the measured
surface point moved by half the fruit's width along the horizontal approach direction
``(sin angle, cos angle, 0)``. :func:`paper_grasp_center` is exactly that. When the map has
fitted a sphere, the grasp centre is the fitted centre (the same point, better estimated), and
the approach is chosen among the viewpoints' horizontal directions for the most clearance.

Candidates: the radial approach from the arm's shoulder, the same turned by +-20/40/60/80 degrees,
and the horizontal directions from each viewpoint; when all of those are blocked (less than 1 cm of
clearance), approaches tilted over a cone around each of the radial ones: 15 and 30 degrees from
above, 15 to 60 degrees from below (an extension of the paper's, whose approach is always level;
harvesters often come from under the truss).

The turns of 60 and 80 degrees (added 2026-12-24) come into a truss from its side: on 100 tuning
plants 23 of 116 ripe reachable fruit had no clear approach among the turns up to 40 degrees, and
with them the harvest picked 77 instead of 74 (docs/RESULTS.md, section "Harvest: approaches from the
side of the truss"); on fresh held-out plants the arm's IK refused most of the approaches they cleared
(the reach check here is geometric). Steeper approaches from above (45 and 60 degrees) picked more
still in the simulator, but there they pass through the truss's stems, which the simulator does not
collide with: they are left out.

Clearance is checked against the map's fruit only, never the simulator's truth. It is measured
between the fingers' and palm's swept volume and the other fruit of the map.

Tool frame of the poses: z = approach direction, y = down (orthogonal to z), x = y cross z (the
fingers close along x, horizontally).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from p2ag.errors import InputError
from p2ag.geometry.transforms import make_transform
from p2ag.types import Fruit, HarvestPlan

UP = np.array([0.0, 0.0, 1.0])


def approach_angle(direction: np.ndarray) -> float:
    """``angle`` of the paper for a horizontal approach direction: atan2(d_x, d_y) (0 = along +y)."""
    d = np.asarray(direction, float)
    return float(math.atan2(d[0], d[1]))


def paper_grasp_center(surface_point: np.ndarray, width_m: float, angle_rad: float) -> np.ndarray:
    """The paper's grasp centre: x + sin(angle) w/2, y + cos(angle) w/2, z unchanged."""
    p = np.asarray(surface_point, dtype=float).copy()
    p[0] += math.sin(angle_rad) * width_m / 2.0
    p[1] += math.cos(angle_rad) * width_m / 2.0
    return p


def tool_pose(center: np.ndarray, approach: np.ndarray, keep_tilt: bool = False) -> np.ndarray:
    """T_base_tool at ``center`` with tool z along the approach made horizontal (the paper's z
    normal to the ground), tool y down, fingers closing along the horizontal tool x. With
    ``keep_tilt`` the approach keeps its vertical component (tool y is then the downward
    direction orthogonal to it; the fingers still close horizontally)."""
    z = np.asarray(approach, float).copy()
    if not keep_tilt:
        z[2] = 0.0
    if np.linalg.norm(z[:2]) < 1e-9:
        raise ValueError("approach direction must have a horizontal component")
    z /= np.linalg.norm(z)
    y = -UP + (UP @ z) * z
    y /= np.linalg.norm(y)
    # y cross z, written out (np.cross costs more than the rest of the pose; the same products)
    x = np.array([y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0]])
    return make_transform(np.column_stack([x, y, z]), np.asarray(center, float))


def segment_point_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - p))


@dataclass
class GraspConfig:
    shoulder_base_m: tuple[float, float, float] = (0.0, 0.0, 0.16)  # arm's shoulder in the base frame
    reach_min_m: float = 0.25
    reach_max_m: float = 0.80
    standoff_m: float = 0.12  # pre-grasp distance before the fruit centre
    finger_gap_m: float = 0.010  # open pads' inner faces this far beyond the fruit's radius
    pad_thickness_m: float = 0.012
    pad_half_height_m: float = 0.012
    pad_ahead_m: float = 0.015  # pads reach this far past the grasp point
    pad_behind_m: float = 0.055  # and this far behind it
    palm_half_width_m: float = 0.06
    palm_half_height_m: float = 0.02
    palm_depth_m: float = 0.03
    safety_m: float = 0.003
    extra_azimuths_deg: tuple[float, ...] = (-80.0, -60.0, -40.0, -20.0, 20.0, 40.0, 60.0, 80.0)  # turned from the radial one
    # tilted approaches (+ = from above), over a cone around each horizontal one: fruit hang, and a
    # truss is often open from below, so the tilts from below go steeper
    extra_elevations_deg: tuple[float, ...] = (-60.0, -45.0, -30.0, -15.0, 15.0, 30.0)
    min_height_m: float = 0.05
    # the target, once held, is pulled straight back to the pre-grasp pose: a fruit it would run into
    # (its centre nearer the pull's line than the two radii, on the side the pull goes) blocks the approach
    carry_target: bool = True


ARM_KEYS = ("shoulder_base_m", "reach_min_m", "reach_max_m", "standoff_m", "min_height_m")


def grasp_config_from_json(data: Any, source: str) -> GraspConfig:
    """A :class:`GraspConfig` from camera.json's ``"arm"`` block (keys ``ARM_KEYS``, all optional)."""
    if data is None:
        return GraspConfig()
    if not isinstance(data, Mapping):
        raise InputError('"arm" must be an object with ' + ", ".join(ARM_KEYS), source)
    unknown = sorted(set(data) - set(ARM_KEYS))
    if unknown:
        raise InputError(f'"arm" has unknown key(s) {unknown}; known: {", ".join(ARM_KEYS)}', source)
    values: dict[str, Any] = {}
    for k, v in data.items():
        vec = np.asarray(v, dtype=float) if isinstance(v, (list, int, float)) and not isinstance(v, bool) else None
        want = (3,) if k == "shoulder_base_m" else ()
        if vec is None or vec.shape != want or not np.all(np.isfinite(vec)):
            raise InputError(f'"arm".{k} must be {"3 numbers" if want else "a number"}, got {v!r}', source)
        values[k] = tuple(float(x) for x in vec) if want else float(vec)
    cfg = GraspConfig(**values)
    if not (0 <= cfg.reach_min_m < cfg.reach_max_m) or cfg.standoff_m <= 0:
        raise InputError('"arm" needs 0 <= reach_min_m < reach_max_m and standoff_m > 0', source)
    return cfg


def grasp_config_to_json(cfg: GraspConfig) -> dict[str, Any]:
    return {k: list(getattr(cfg, k)) if k == "shoulder_base_m" else getattr(cfg, k) for k in ARM_KEYS}



@dataclass
class GraspCandidate:
    viewpoint: str | None
    approach: np.ndarray  # unit, horizontal
    center: np.ndarray
    clearance_m: float  # free space around the approach corridor (negative: something in the way)
    reachable: bool
    T_base_grasp: np.ndarray
    T_base_pregrasp: np.ndarray
    gaps: dict[int, float] | None = None  # the gap to each other map fruit, by id (GraspPlanner.gaps)


class GraspPlanner:
    """Grasp candidates for a fruit of the map: one horizontal approach per viewpoint (and radial).

    ``reach_fn(T_base_tool) -> bool`` (for instance the simulator's IK) replaces the geometric
    reach check when given.
    """

    def __init__(self, config: GraspConfig | None = None, reach_fn: Callable[[np.ndarray], bool] | None = None):
        self.config = config or GraspConfig()
        self.reach_fn = reach_fn

    def geometric_reach(self, point: np.ndarray) -> bool:
        c = self.config
        d = float(np.linalg.norm(np.asarray(point, float) - np.asarray(c.shoulder_base_m)))
        return c.reach_min_m <= d <= c.reach_max_m and float(point[2]) >= c.min_height_m

    def reachable(self, T_base_tool: np.ndarray) -> bool:
        if not self.geometric_reach(T_base_tool[:3, 3]):
            return False
        return True if self.reach_fn is None else bool(self.reach_fn(T_base_tool))

    def clearance(self, center: np.ndarray, approach: np.ndarray, radius: float,
                  others: Sequence[tuple[np.ndarray, float]]) -> float:
        """Smallest gap between the fingers' swept volume and any other fruit (negative: collision);
        1.0 with no other fruit. The gaps one by one: :meth:`gaps`."""
        if not others:
            return 1.0
        gap = float(np.min(self.gaps(center, approach, radius, others)))
        return float(gap if math.isfinite(gap) else 1.0)

    def gaps(self, center: np.ndarray, approach: np.ndarray, radius: float,
             others: Sequence[tuple[np.ndarray, float]]) -> np.ndarray:
        """The gap between the fingers' swept volume and each of ``others`` (negative: collision).

        The fingers are two pads beside the fruit (tool x), from ``radius + finger_gap_m`` to
        ``radius + finger_gap_m + pad_thickness_m`` off the approach axis, ``pad_half_height_m``
        above and below it; they sweep along the approach from the pre-grasp pose to the grasp,
        reaching ``pad_ahead_m`` beyond the fruit's centre plane and ``pad_behind_m`` behind the
        grasp point; the palm (``palm_*``) sweeps behind them. With ``carry_target`` the target
        itself counts too: the pull carries it straight back to the pre-grasp pose, so a fruit that
        lies toward the arm, nearer the pull's line than the two radii, is in the way (one it merely
        touches at rest, beside or behind, is not: the pull moves the target away from it).
        Leaves and stems yield, so only fruit count as obstacles.
        """
        c = self.config
        T = tool_pose(center, approach, keep_tilt=True)
        R = T[:3, :3]
        x0 = radius + c.finger_gap_m
        x1 = x0 + c.pad_thickness_m
        z0 = -(c.standoff_m + radius) - c.pad_behind_m
        z1 = c.pad_ahead_m
        pad_c = np.array([0.5 * (x0 + x1), 0.0, 0.5 * (z0 + z1)])
        pad_half = np.array([0.5 * (x1 - x0), c.pad_half_height_m, 0.5 * (z1 - z0)])
        # the palm, behind the pads, swept from the pre-grasp pose
        pz0 = -(c.standoff_m + radius) - c.pad_behind_m - c.palm_depth_m
        pz1 = -c.pad_behind_m
        palm_c = np.array([0.0, 0.0, 0.5 * (pz0 + pz1)])
        palm_half = np.array([c.palm_half_width_m, c.palm_half_height_m, 0.5 * (pz1 - pz0)])
        if not others:
            return np.zeros(0)
        C = np.array([np.asarray(oc, float) for oc, _ in others]).reshape(-1, 3)
        rad = np.array([float(r) for _, r in others])
        P = (C - np.asarray(center, float)) @ R  # obstacle centres in the tool frame
        P[:, 0] = np.abs(P[:, 0])  # the two pads mirror each other across the tool's y-z plane
        d_pad = np.linalg.norm(np.maximum(np.abs(P - pad_c) - pad_half, 0.0), axis=1)
        d_palm = np.linalg.norm(np.maximum(np.abs(P - palm_c) - palm_half, 0.0), axis=1)
        gap = np.minimum(d_pad, d_palm) - rad - c.safety_m
        if c.carry_target:
            # the held fruit's path: its centre runs from the grasp point back to the pre-grasp pose (z <= 0)
            along = np.clip(P[:, 2], -(c.standoff_m + radius), 0.0)
            d_line = np.linalg.norm(P - np.column_stack([np.zeros(len(P)), np.zeros(len(P)), along]), axis=1)
            carried = np.where(P[:, 2] < 0.0, d_line - radius - rad, np.inf)
            gap = np.minimum(gap, carried)
        return gap

    def candidates(self, fruit: Fruit, others: Sequence[Fruit],
                   view_positions: Mapping[str, np.ndarray] | None = None) -> list[GraspCandidate]:
        center = np.asarray(fruit.center_base_m, float)
        dirs: list[tuple[str | None, np.ndarray]] = []
        shoulder = np.asarray(self.config.shoulder_base_m)
        radial = center - shoulder
        radial[2] = 0
        if np.linalg.norm(radial) > 1e-6:
            radial = radial / np.linalg.norm(radial)
            dirs.append((None, radial))
            for az in self.config.extra_azimuths_deg:
                a = math.radians(az)
                rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
                dirs.append((f"radial{az:+.0f}", rz @ radial))
        for name, pos in (view_positions or {}).items():
            d = center - np.asarray(pos, float)
            d[2] = 0
            if np.linalg.norm(d) > 1e-3:
                dirs.append((name, d / np.linalg.norm(d)))
        # tilted approaches (from above / below), tried after the horizontal ones, when those are blocked
        tilted = []
        for name, a in dirs[:1 + len(self.config.extra_azimuths_deg)]:
            for el in self.config.extra_elevations_deg:
                e = math.radians(el)
                tilted.append((f"{name or 'radial'}/el{el:+.0f}", math.cos(e) * a - math.sin(e) * UP))
        dirs += tilted
        rest = [o for o in others if o.id != fruit.id]
        obstacles = [(o.center_base_m, o.radius_m) for o in rest]
        out = []
        for name, a in dirs:
            T_g = tool_pose(center, a, keep_tilt=True)
            T_p = tool_pose(center - a * (self.config.standoff_m + fruit.radius_m), a, keep_tilt=True)
            ok = self.reachable(T_g) and self.reachable(T_p)
            gaps = self.gaps(center, a, fruit.radius_m, obstacles) if obstacles else np.zeros(0)
            gap = float(np.min(gaps)) if len(gaps) else 1.0
            out.append(GraspCandidate(name, a, center, gap if math.isfinite(gap) else 1.0, ok, T_g, T_p,
                                      {int(o.id): float(g) for o, g in zip(rest, gaps)}))
        return out

    def ranked(self, fruit: Fruit, others: Sequence[Fruit],
               view_positions: Mapping[str, np.ndarray] | None = None) -> list[GraspCandidate]:
        """Every candidate, best first: reachable first, then a comfortable clearance (1 cm), then
        the paper's horizontal approach, then more clearance; among near-equal ones the radial approach."""
        return sorted(self.candidates(fruit, others, view_positions), reverse=True,
                      key=lambda g: (g.reachable, round(min(g.clearance_m, 0.01), 3), abs(g.approach[2]) < 1e-9,
                                     round(min(g.clearance_m, 0.05), 3), g.viewpoint is None))

    def best(self, fruit: Fruit, others: Sequence[Fruit],
             view_positions: Mapping[str, np.ndarray] | None = None) -> GraspCandidate | None:
        cands = self.ranked(fruit, others, view_positions)
        return cands[0] if cands else None

    def plan(self, fruit: Fruit, probability: float, others: Sequence[Fruit],
             view_positions: Mapping[str, np.ndarray] | None = None, reason: str = "",
             grasp: GraspCandidate | None = None) -> HarvestPlan:
        """The plan for ``fruit`` by its best approach (or by ``grasp``, one of its candidates)."""
        g = grasp if grasp is not None else self.best(fruit, others, view_positions)
        if g is None:
            return HarvestPlan(fruit_id=None, probability=probability, reason="no approach direction")
        return HarvestPlan(fruit_id=fruit.id, probability=float(probability), reason=reason, viewpoint=g.viewpoint,
                           grasp_center_base_m=g.center, approach_dir_base=g.approach,
                           T_base_pregrasp=g.T_base_pregrasp, T_base_grasp=g.T_base_grasp, reachable=g.reachable,
                           target_radius_m=float(fruit.radius_m))


def plan_to_json(plan: HarvestPlan, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    def vec(a: Any, nd: int = 5) -> Any:
        if a is None:
            return None
        a = np.asarray(a)
        return [round(float(x), nd) for x in a.reshape(-1)] if a.ndim == 1 else [[round(float(x), nd) for x in r] for r in a]

    out = {
        "pick": plan.pick,
        "fruit_id": plan.fruit_id,
        "probability": round(float(plan.probability), 4),
        "reason": plan.reason,
        "viewpoint": plan.viewpoint,
        "grasp_center_base_m": vec(plan.grasp_center_base_m),
        "approach_dir_base": vec(plan.approach_dir_base),
        "approach_angle_rad": None if plan.approach_dir_base is None else round(approach_angle(plan.approach_dir_base), 4),
        "T_base_pregrasp": vec(plan.T_base_pregrasp),
        "T_base_grasp": vec(plan.T_base_grasp),
        "reachable": plan.reachable,
        "target_radius_m": None if plan.target_radius_m is None else round(float(plan.target_radius_m), 5),
    }
    if extra:
        out.update(extra)
    return out
