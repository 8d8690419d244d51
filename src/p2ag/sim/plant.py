"""Procedural tomato plants: a pure-numpy description (no MuJoCo) made from a seed.

:func:`generate_plant` returns a :class:`PlantSpec`: a main stem (polyline) with nodes, compound
leaves (a rachis with pairs of leaflets and a terminal one), trusses of 2 to 8 fruit on
peduncles, and the fruit themselves, each with its class (``ripe``, ``half_ripe``, ``unripe``,
``rotten``), variety (``normal`` 55-90 mm, ``cherry`` 18-35 mm across), centre, radii (a
slightly flattened ellipsoid: ``radii_m = (rx, ry, rz)`` in the fruit's own axes, ``rz`` the
vertical, shorter one), orientation ``R_base_fruit`` and the point where its pedicel joins the
peduncle. Everything is in the robot base frame (z up); the plant stands at ``base_m`` on the
floor, in front of the robot along +x.

Each fruit ripens: one continuous maturity, painted on its surface by :mod:`p2ag.sim.ripening`
(colour spreading from the blossom end, green shoulders, mottling), and its class is Laboro's rule
on the coloured share of that surface (``FruitSpec.maturity``, ``coloured_share``, ``usda_stage``).
:data:`LABORO_HSV` holds the hue/saturation/value statistics of the Laboro tomato masks
(``python -m p2ag.sim.colour_stats``) that the painted colours were calibrated against.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field

import numpy as np

from p2ag.choices import LABELS as FRUIT_CLASSES
from p2ag.geometry.transforms import rot_x, rot_y, rot_z
from p2ag.sim.ripening import (Z_HUE_MAX, FruitColour, coloured_mask, coloured_share, laboro_class, mean_skin_rgb,
                               usda_stage)

VARIETIES = ("normal", "cherry")

# Per-fruit median colour in OpenCV HSV (H in [0,180), S, V in [0,255]); mean and standard
# deviation over the fruit of each Laboro class (train split, 149 photos, both sizes pooled;
# masks eroded by 2 px): output of `python -m p2ag.sim.colour_stats`, 2026-12-14.
#   fully_ripened n=323  hue 10.3+-4.9  sat 189.3+-27.2 val 144.4+-43.7
#   half_ripened  n=341  hue 19.5+-6.7  sat 177.9+-33.9 val 139.6+-44.7
#   green         n=1306 hue 38.7+-4.8  sat 162.5+-32.5 val 110.5+-36.8
LABORO_HSV = {
    "ripe": {"h": (10.3, 4.9), "s": (189.3, 27.2), "v": (144.4, 43.7)},
    "half_ripe": {"h": (19.5, 6.7), "s": (177.9, 33.9), "v": (139.6, 44.7)},
    "unripe": {"h": (38.7, 4.8), "s": (162.5, 32.5), "v": (110.5, 36.8)},
}
# Fruit diameters (m) of the two varieties.
DIAMETER_RANGE_M = {"normal": (0.055, 0.090), "cherry": (0.018, 0.035)}


@dataclass(frozen=True)
class Foliage:
    """How crowded a plant is (``--foliage``): multipliers and counts on the generator's draws.

    ``normal`` is the plant as it always was (every multiplier 1, nothing added; the same seed
    gives the same plant, bit for bit); ``dense`` is a crop nobody pruned for the robot: larger
    leaflets and more of them, a leaf kept on every truss node, trusses nearer each other and
    turned towards the robot (clusters in front of clusters), more fruit per truss, and extra
    leaflets hung in front of the trusses; ``sparse`` is a crop deleafed for the robot.
    """

    name: str = "normal"
    leaf_size: float = 1.0  # leaflet length multiplier
    extra_leaflet_pairs: int = 0  # added to the 3-5 pairs of every compound leaf
    truss_leaf_skip: float = 0.4  # probability that a truss node carries no leaf
    node_spacing: float = 1.0  # multiplier on the 6-10 cm between nodes
    truss_spread: float = 1.0  # multiplier on the trusses' azimuth spread around the robot direction
    n_trusses: tuple[int, int] = (2, 4)
    extra_fruit: int = 0  # added to the most fruit a truss can carry
    front_leaflets: tuple[int, int] = (0, 0)  # leaflets hung between each truss and the robot (min, max)
    front_offset_m: tuple[float, float] = (0.05, 0.1)  # how far in front of the cluster they hang


FOLIAGE = {
    "sparse": Foliage("sparse", leaf_size=0.75, extra_leaflet_pairs=-1, truss_leaf_skip=0.8),
    "normal": Foliage(),
    "dense": Foliage("dense", leaf_size=1.35, extra_leaflet_pairs=2, truss_leaf_skip=0.0, node_spacing=0.75,
                     truss_spread=0.45, n_trusses=(3, 5), extra_fruit=2, front_leaflets=(3, 6)),
}
FOLIAGE_LEVELS = tuple(FOLIAGE)


def foliage_of(level: "str | Foliage") -> Foliage:
    """The :class:`Foliage` of a level name (``sparse``, ``normal``, ``dense``) or the object itself."""
    if isinstance(level, Foliage):
        return level
    if level not in FOLIAGE:
        raise ValueError(f"foliage must be one of {', '.join(FOLIAGE_LEVELS)}, got {level!r}")
    return FOLIAGE[level]


def hsv_cv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    """OpenCV-scale HSV (H [0,180), S, V [0,255]) to RGB floats in [0, 1]."""
    return np.array(colorsys.hsv_to_rgb((h % 180.0) / 180.0, min(max(s, 0.0), 255.0) / 255.0, min(max(v, 0.0), 255.0) / 255.0))


#: Maturity as a function of the generator's ripeness draw (lower trusses and fruit near the stem
#: riper; a point mass at 0 and 1 from clipping): piecewise linear through these knots, placed at the
#: draw's quantiles so that the classes measured on the painted surface come out near Laboro's balance
#: (about 16 % fully ripened, 17 % half ripened, 66 % green; rotten fruit apart).
MATURITY_KNOTS = ((0.0, 0.0), (0.30, 0.04), (0.533, 0.30), (0.82, 0.87), (1.0, 1.0))


def maturity_of_draw(draw: float) -> float:
    """The continuous maturity in [0, 1] of a fruit whose ripeness draw is ``draw`` (:data:`MATURITY_KNOTS`)."""
    xs, ys = zip(*MATURITY_KNOTS)
    return float(np.interp(float(draw), xs, ys))


def _fruit_colour(seed: int, fruit_id: int, draw: float, rotten: bool, rng: np.random.Generator) -> FruitColour:
    """A fruit's :class:`~p2ag.sim.ripening.FruitColour`. From the plant's stream it takes the draws
    the uniform colour of earlier versions took, in the same order (so every later draw, and the
    plant's geometry, stay as they were); the shape of its pattern comes from a stream of its own."""
    maturity = maturity_of_draw(draw)
    rot = 0.0
    if rotten:  # rotten fruit had coloured (ripe or half-ripe) skin under the rot
        maturity = max(maturity, 0.45 + 0.55 * rng.random())
    z_hue, z_sat, z_val = rng.standard_normal(), rng.standard_normal(), rng.standard_normal()
    z_hue = float(np.clip(z_hue, -Z_HUE_MAX, Z_HUE_MAX))  # cut after the draw: the stream stays as it was
    if rotten:
        rot = 0.25 + 0.3 * rng.random()
        z_sat -= rng.random()
        z_val -= rng.random()
    own = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A3C, 0xC010, int(fruit_id)]))
    return FruitColour(maturity=float(maturity), z_hue=float(z_hue), z_sat=float(z_sat), z_val=float(z_val),
                       blossom_hue_drop=float(own.uniform(1.0, 6.0)), shoulder=float(own.uniform(0.0, 1.0) ** 1.5),
                       pattern_seed=int(own.integers(0, 2**31)), rot=float(rot))


def _paint_class(colour: FruitColour, radii: np.ndarray, rotten: bool) -> tuple[str, float, str, np.ndarray]:
    """(class, coloured share, USDA stage, mean RGBA of the surface) of a fruit painted from ``colour``:
    the class is Laboro's rule on the coloured share (``rotten`` for a rotten fruit)."""
    share = round(coloured_share(coloured_mask(colour, radii), radii), 4)
    cls = "rotten" if rotten else laboro_class(share)
    return cls, share, usda_stage(share), np.array([*mean_skin_rgb(colour, share), 1.0])


@dataclass
class FruitSpec:
    id: int
    cls: str  # one of FRUIT_CLASSES
    variety: str  # "normal" | "cherry"
    center_base_m: np.ndarray  # (3,)
    radii_m: np.ndarray  # (3,) semi-axes along the fruit's x, y, z (z vertical, shortest)
    R_base_fruit: np.ndarray  # (3, 3) the fruit's axes in the base frame (small tilt)
    truss: int
    attach_base_m: np.ndarray  # (3,) where the pedicel meets the peduncle
    rgba: np.ndarray  # (4,) albedo
    specular: float
    shininess: float
    texture: str  # "smooth" or "rotten" (dark patches)
    calyx_rgba: np.ndarray  # (4,)
    maturity: float = 0.0  # in [0, 1]: how far ripening went (p2ag.sim.ripening)
    coloured_share: float = 0.0  # share of the visible surface that shows colour; ``cls`` is cut on it
    usda_stage: str = "green"  # USDA colour stage of that share (p2ag.sim.ripening.USDA_STAGES)
    colour: FruitColour | None = None  # the draws the surface is painted from (None: a uniform ``rgba``)

    @property
    def top_base_m(self) -> np.ndarray:
        """Top of the fruit (where the calyx sits)."""
        return self.center_base_m + self.R_base_fruit[:, 2] * self.radii_m[2]


@dataclass
class Leaflet:
    center_base_m: np.ndarray  # (3,)
    radii_m: np.ndarray  # (3,) half length, half width, half thickness
    R_base_leaflet: np.ndarray  # (3, 3) x along the leaflet, z its normal
    rgba: np.ndarray  # (4,)
    texture: int  # index of one of the plant's leaf textures


@dataclass
class Leaf:
    node: int
    rachis_base_m: np.ndarray  # (K, 3) polyline from the stem outwards
    leaflets: list[Leaflet] = field(default_factory=list)


@dataclass
class Truss:
    id: int
    node: int
    peduncle_base_m: np.ndarray  # (K, 3) polyline from the stem outwards
    fruit_ids: list[int] = field(default_factory=list)


@dataclass
class PlantSpec:
    """A whole plant in the base frame (see the module docstring)."""

    seed: int
    variety: str
    base_m: np.ndarray  # (3,) foot of the stem, on the floor
    stem_base_m: np.ndarray  # (K, 3) polyline of the main stem
    stem_radius_m: float
    node_base_m: np.ndarray  # (M, 3) node positions on the stem
    leaves: list[Leaf]
    trusses: list[Truss]
    fruits: list[FruitSpec]
    stem_rgba: np.ndarray
    leaf_rgba: np.ndarray
    foliage: str = "normal"  # the level it was made with (Foliage.name)

    @property
    def centroid_base_m(self) -> np.ndarray:
        """Centre of the fruit-bearing region: the mean of the fruit centres (the point the
        quarter-sphere viewpoints look at)."""
        if not self.fruits:
            return self.node_base_m.mean(axis=0)
        return np.mean([f.center_base_m for f in self.fruits], axis=0)

    def fruit(self, fruit_id: int) -> FruitSpec:
        for f in self.fruits:
            if f.id == fruit_id:
                return f
        raise KeyError(fruit_id)


def _polyline_point(poly: np.ndarray, s: float) -> np.ndarray:
    """Point at fraction ``s`` in [0, 1] of the polyline's length."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = s * cum[-1]
    i = int(np.clip(np.searchsorted(cum, t) - 1, 0, len(seg) - 1))
    f = (t - cum[i]) / max(seg[i], 1e-12)
    return poly[i] + f * (poly[i + 1] - poly[i])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is slow on tiny arrays)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _ellipsoids_overlap(c1, r1, c2, r2, margin=0.002) -> bool:
    return float(np.linalg.norm(c1 - c2)) < max(r1) + max(r2) + margin


def generate_plant(
    seed: int,
    base_m: np.ndarray = (0.95, 0.0, -0.6),
    variety: str | None = None,
    first_fruit_id: int = 1,
    fruit_zone_z: tuple[float, float] = (-0.15, 0.45),
    n_trusses: tuple[int, int] | None = None,
    rotten_probability: float = 0.08,
    towards_robot_deg: float = 180.0,
    foliage: "str | Foliage" = "normal",
) -> PlantSpec:
    """Draw one plant from ``seed`` (the same seed gives the same plant).

    ``base_m`` is the foot of the stem in the base frame (on the floor); ``variety`` forces
    ``normal`` or ``cherry`` (default: drawn, 65 % normal); fruit ids run from
    ``first_fruit_id``; trusses hang in ``fruit_zone_z`` (base-frame heights) and face the
    robot (``towards_robot_deg``: azimuth of the robot seen from the plant, 180 = -x).
    ``foliage`` (a :data:`FOLIAGE` level or a :class:`Foliage`) sets how crowded the plant is;
    ``n_trusses`` overrides the level's range of trusses.
    """
    fol = foliage_of(foliage)
    if n_trusses is None:
        n_trusses = fol.n_trusses
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A3C]))
    base = np.asarray(base_m, dtype=np.float64).reshape(3)
    if variety is None:
        variety = "normal" if rng.random() < 0.65 else "cherry"
    if variety not in VARIETIES:
        raise ValueError(f"variety must be one of {VARIETIES}, got {variety!r}")

    # ---- stem: from the floor to above the fruit zone, gently wandering
    top_z = fruit_zone_z[1] + rng.uniform(0.45, 0.7)
    n_pts = 12
    zs = np.linspace(base[2], top_z, n_pts)
    drift = np.cumsum(rng.normal(0.0, 0.012, size=(n_pts, 2)), axis=0)
    drift -= drift[0]
    stem = np.column_stack([base[0] + drift[:, 0], base[1] + drift[:, 1], zs])
    stem_radius = rng.uniform(0.006, 0.009)
    stem_len = float(np.linalg.norm(np.diff(stem, axis=0), axis=1).sum())

    # ---- nodes along the upper stem, every 0.09-0.14 m
    nodes = []
    s = (fruit_zone_z[0] - 0.15 - base[2]) / (top_z - base[2])
    while s < 0.98:
        nodes.append(_polyline_point(stem, max(s, 0.02)))
        s += rng.uniform(0.06, 0.1) * fol.node_spacing / stem_len
    nodes_arr = np.array(nodes)

    toward = math.radians(towards_robot_deg)
    phyllo = rng.uniform(0, 2 * math.pi)
    leaf_hue = rng.uniform(0.22, 0.30)
    leaf_base = np.array([*colorsys.hsv_to_rgb(leaf_hue, rng.uniform(0.5, 0.72), rng.uniform(0.45, 0.7)), 1.0])
    stem_rgba = np.array([*colorsys.hsv_to_rgb(leaf_hue - 0.03, rng.uniform(0.35, 0.55), rng.uniform(0.55, 0.75)), 1.0])

    # ---- trusses: on nodes inside the fruit zone, facing the robot
    zone_nodes = [i for i, p in enumerate(nodes_arr) if fruit_zone_z[0] + 0.1 <= p[2] <= fruit_zone_z[1] + 0.1]
    k = int(rng.integers(n_trusses[0], n_trusses[1] + 1))
    k = min(k, len(zone_nodes))
    truss_nodes = sorted(rng.choice(zone_nodes, size=k, replace=False).tolist()) if k else []

    fruits: list[FruitSpec] = []
    trusses: list[Truss] = []
    next_id = int(first_fruit_id)
    for t_idx, node in enumerate(truss_nodes):
        n0 = nodes_arr[node]
        az = toward + rng.uniform(-1.1, 1.1) * fol.truss_spread
        d = np.array([math.cos(az), math.sin(az), 0.0])
        length = rng.uniform(0.10, 0.17) if variety == "normal" else rng.uniform(0.12, 0.2)
        m = 7
        ts = np.linspace(0.0, 1.0, m)
        droop = rng.uniform(0.04, 0.1)
        ped = n0 + np.outer(ts * length, d) + np.outer(0.04 * np.sin(ts * math.pi) - droop * ts**2, [0, 0, 1])
        ped += np.outer(ts, rng.normal(0, 0.01, 3)) * np.array([1, 1, 0.3])
        truss = Truss(t_idx, node, ped)
        # maturity: lower trusses riper; fruit nearer the stem riper than distal ones
        maturity = np.clip(1.0 - (n0[2] - fruit_zone_z[0]) / (fruit_zone_z[1] - fruit_zone_z[0] + 1e-9), 0, 1)
        maturity = float(np.clip(maturity + rng.normal(0, 0.3), 0, 1))
        n_fruit = int(rng.integers(2, 9 + fol.extra_fruit)) if variety == "cherry" else int(rng.integers(2, 7 + fol.extra_fruit))
        dmin, dmax = DIAMETER_RANGE_M[variety]
        mean_d = rng.uniform(dmin + 0.2 * (dmax - dmin), dmax - 0.15 * (dmax - dmin))
        for j in range(n_fruit):
            diam = float(np.clip(rng.normal(mean_d, 0.08 * (dmax - dmin) + 0.002), dmin, dmax))
            r_xy = diam / 2.0
            flat = rng.uniform(0.78, 0.9) if variety == "normal" else rng.uniform(0.86, 0.96)
            rx, ry = r_xy * rng.uniform(0.97, 1.03), r_xy * rng.uniform(0.97, 1.03)
            radii = np.array([rx, ry, min(rx, ry) * flat])
            placed = False
            for _ in range(25):
                s_att = 0.25 + 0.75 * (j + rng.uniform(-0.3, 0.3)) / max(n_fruit - 1, 1) if n_fruit > 1 else 0.6
                s_att = float(np.clip(s_att, 0.15, 1.0))
                attach = _polyline_point(ped, s_att)
                side = rng.normal(0, 1.0, 2)
                side = side / (np.linalg.norm(side) + 1e-9) * rng.uniform(0.0, 1.2) * r_xy
                pedicel = rng.uniform(0.008, 0.02) if variety == "normal" else rng.uniform(0.006, 0.014)
                center = attach + np.array([side[0], side[1], -(pedicel + radii[2])])
                if all(not _ellipsoids_overlap(center, radii, f.center_base_m, f.radii_m) for f in fruits):
                    placed = True
                    break
            if not placed:
                continue
            mat = float(np.clip(maturity + 0.25 * (1 - s_att) - 0.05 + rng.normal(0, 0.15), 0, 1))
            rotten = rng.random() < rotten_probability
            R = rot_z(rng.uniform(0, 2 * math.pi)) @ rot_x(rng.normal(0, 0.12)) @ rot_y(rng.normal(0, 0.12))
            calyx = np.array([*colorsys.hsv_to_rgb(rng.uniform(0.22, 0.3), rng.uniform(0.55, 0.8), rng.uniform(0.3, 0.5)), 1.0])
            if rotten:
                calyx[:3] *= rng.uniform(0.5, 0.8)
            colour = _fruit_colour(seed, next_id, mat, rotten, rng)
            cls, share, stage, rgba = _paint_class(colour, radii, rotten)
            fruits.append(
                FruitSpec(
                    id=next_id, cls=cls, variety=variety, center_base_m=center, radii_m=radii, R_base_fruit=R,
                    truss=t_idx, attach_base_m=attach, rgba=rgba,
                    specular=rng.uniform(0.05, 0.15) if rotten else rng.uniform(0.45, 0.8),
                    shininess=rng.uniform(0.05, 0.2) if rotten else rng.uniform(0.6, 0.9),
                    texture="rotten" if rotten else "smooth", calyx_rgba=calyx,
                    maturity=colour.maturity, coloured_share=share, usda_stage=stage, colour=colour,
                )
            )
            truss.fruit_ids.append(next_id)
            next_id += 1
        trusses.append(truss)

    # ---- compound leaves on every node that is not a truss (and a few that are)
    leaves: list[Leaf] = []
    for i, n0 in enumerate(nodes_arr):
        if i in truss_nodes and rng.random() < fol.truss_leaf_skip:
            continue
        az = phyllo + i * math.radians(137.5)
        d = np.array([math.cos(az), math.sin(az), 0.0])
        length = rng.uniform(0.3, 0.5)
        up = rng.uniform(0.05, 0.25)
        droop = rng.uniform(0.1, 0.3)
        m = 8
        ts = np.linspace(0, 1, m)
        rachis = n0 + np.outer(ts * length, d) + np.outer(up * ts - droop * ts**2 * length, [0, 0, 1])
        leaf = Leaf(i, rachis)
        n_pairs = int(rng.integers(3 + fol.extra_leaflet_pairs, 6 + fol.extra_leaflet_pairs))
        positions = [(0.2 + 0.7 * p / max(n_pairs - 1, 1), side, 1.0) for p in range(n_pairs) for side in (-1, 1)] + [(1.0, 0, 1.0)]
        positions += [(0.2 + 0.7 * (p + 0.5) / max(n_pairs - 1, 1), side, 0.45) for p in range(n_pairs - 1) for side in (-1, 1)]
        size_scale = rng.uniform(0.8, 1.25)
        for s_pos, side, small in positions:
            p = _polyline_point(rachis, min(s_pos, 1.0))
            tangent = _polyline_point(rachis, min(s_pos + 0.02, 1.0)) - _polyline_point(rachis, max(s_pos - 0.02, 0.0))
            tangent /= np.linalg.norm(tangent) + 1e-12
            half_len = small * size_scale * rng.uniform(0.035, 0.06) * (1.15 if side == 0 else 1.0) * fol.leaf_size
            radii = np.array([half_len, half_len * rng.uniform(0.4, 0.55), 0.0012])
            # leaflet axis: sideways from the rachis (terminal one along it), drooping, rolled
            side_dir = _cross(np.array([0.0, 0.0, 1.0]), tangent)
            side_dir /= np.linalg.norm(side_dir) + 1e-12
            axis = tangent if side == 0 else (side * side_dir * 0.85 + tangent * 0.5)
            axis = axis / np.linalg.norm(axis)
            axis = axis + np.array([0, 0, -rng.uniform(0.1, 0.6)])
            axis /= np.linalg.norm(axis)
            normal = _cross(axis, _cross(np.array([0.0, 0.0, 1.0]), axis))
            normal /= np.linalg.norm(normal) + 1e-12
            roll = rng.normal(0, 0.5)
            y_ax = _cross(normal, axis)
            R = np.column_stack([axis, y_ax, normal]) @ rot_x(roll)
            center = p + axis * half_len * 0.95
            col = leaf_base.copy()
            col[:3] = np.clip(col[:3] * rng.uniform(0.8, 1.2) + rng.normal(0, 0.02, 3), 0, 1)
            leaf.leaflets.append(Leaflet(center, radii, R, col, int(rng.integers(0, 3))))
        leaves.append(leaf)
    if fol.front_leaflets[1] > 0:
        leaves += _front_leaves(seed, fol, nodes_arr, trusses, fruits, toward, leaf_base)

    return PlantSpec(
        seed=int(seed), variety=variety, base_m=base, stem_base_m=stem, stem_radius_m=float(stem_radius),
        node_base_m=nodes_arr, leaves=leaves, trusses=trusses, fruits=fruits, stem_rgba=stem_rgba, leaf_rgba=leaf_base,
        foliage=fol.name,
    )


def _front_leaves(seed: int, fol: Foliage, nodes: np.ndarray, trusses: list[Truss], fruits: list[FruitSpec],
                  toward: float, leaf_base: np.ndarray) -> list[Leaf]:
    """Leaves that hang between each truss and the robot (``Foliage.front_leaflets``): a rachis from
    the node above the truss, drooping over the cluster, with broad leaflets facing the robot.
    Drawn from their own stream of ``seed``, after the plant, so the rest of the plant is unchanged."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A3C, 0xF0]))
    by_id = {f.id: f for f in fruits}
    out: list[Leaf] = []
    for t in trusses:
        cl = [by_id[i].center_base_m for i in t.fruit_ids if i in by_id]
        if not cl:
            continue
        c = np.mean(cl, axis=0)
        node = min(t.node + 1, len(nodes) - 1)
        n0 = nodes[node]
        az = math.atan2(c[1] - n0[1], c[0] - n0[0]) + rng.normal(0, 0.25)
        toward_dir = np.array([math.cos(toward), math.sin(toward), 0.0])
        front = c + toward_dir * rng.uniform(*fol.front_offset_m) + np.array([0, 0, rng.uniform(-0.01, 0.04)])
        mid = 0.5 * (n0 + front) + np.array([0, 0, rng.uniform(0.02, 0.06)])
        ts = np.linspace(0, 1, 8)[:, None]
        rachis = (1 - ts) ** 2 * n0 + 2 * (1 - ts) * ts * mid + ts**2 * front
        leaf = Leaf(node, rachis)
        k = int(rng.integers(fol.front_leaflets[0], fol.front_leaflets[1] + 1))
        side = np.array([-math.sin(toward), math.cos(toward), 0.0])
        for _ in range(k):
            half_len = rng.uniform(0.045, 0.075) * fol.leaf_size
            radii = np.array([half_len, half_len * rng.uniform(0.45, 0.6), 0.0012])
            center = front + side * rng.uniform(-0.08, 0.08) + np.array([0, 0, rng.uniform(-0.07, 0.05)]) \
                + toward_dir * rng.uniform(-0.02, 0.02)
            # a leaflet hanging down, its face turned to the robot (normal along toward_dir, tilted)
            ang = rng.uniform(-0.9, 0.9)
            axis = np.array([0.0, 0.0, -1.0]) * math.cos(ang) + side * math.sin(ang)
            normal = toward_dir + rng.normal(0, 0.25, 3) * np.array([1, 1, 0.5])
            normal -= axis * (normal @ axis)
            normal /= np.linalg.norm(normal) + 1e-12
            R = np.column_stack([axis, _cross(normal, axis), normal])
            col = leaf_base.copy()
            col[:3] = np.clip(col[:3] * rng.uniform(0.8, 1.2) + rng.normal(0, 0.02, 3), 0, 1)
            leaf.leaflets.append(Leaflet(center, radii, R, col, int(rng.integers(0, 3))))
        out.append(leaf)
    return out
