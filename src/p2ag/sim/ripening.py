"""How a simulated tomato ripens: one continuous maturity, painted on the fruit as a surface pattern.

Real tomatoes colour from the blossom end (the bottom, away from the calyx) upwards; the shoulders
round the calyx stay green longest; the coloured part is mottled and its hue is lower (redder) at
the blossom end than at the equator. The USDA colour stages (7 CFR 51.1860) and the Laboro Tomato
classes are both cut on the share of the surface that shows colour, so here the class is *measured*
on the painted surface, never drawn beside it:

- :func:`fruit_surface` paints one fruit's texture from its :class:`FruitColour` (maturity and the
  fruit's own colour draws): an equirectangular image (rows: polar angle from the calyx at row 0 to
  the blossom end; columns: azimuth), which is how MuJoCo maps a 2D texture onto an ellipsoid geom,
  and the mask of the texels that show colour;
- :func:`coloured_share` is the area-weighted share of the visible surface (the ellipsoid outside the
  cap the calyx covers) that shows colour;
- :func:`laboro_class` (fully ripened >= 90 % red, half ripened 30-89 %, green < 30 %: the Laboro
  Tomato annotation rule) and :func:`usda_stage` (green 0 %, breakers <= 10 %, turning 10-30 %,
  pink 30-60 %, light red 60-90 %, red > 90 %) turn the share into labels.

Every draw comes from the plant's random stream (:func:`p2ag.sim.plant.generate_plant`) or from a
stream of its own seeded with the plant seed and fruit id, so the same seed paints the same fruit.
The colours were calibrated so that rendered fruit measure like the Laboro photos
(``benchmarks/bench_sim_ripening.py`` prints the comparison; docs/SIMULATOR.md describes the model).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

#: Texture size of one fruit (width = azimuth, height = polar angle).
TEXTURE_W, TEXTURE_H = 96, 48
#: Polar angle (rad, from the top) of the cap under the calyx: not counted as visible surface.
CALYX_CAP_RAD = 0.35
#: Laboro Tomato's classes by coloured share: fully ripened >= 90 %, half ripened 30-89 %, green < 30 %.
LABORO_RIPE_SHARE = 0.90
LABORO_HALF_RIPE_SHARE = 0.30
#: USDA colour stages (7 CFR 51.1860) and the upper end of each stage's coloured share.
USDA_STAGES = ("green", "breakers", "turning", "pink", "light_red", "red")
_USDA_UPPER = (0.0, 0.10, 0.30, 0.60, 0.90)
#: Shares below this count as "no colour" (USDA green: 0 %; one stray texel is not a breaker).
NO_COLOUR_SHARE = 0.005

# Albedo colours (OpenCV HSV: H in [0, 180), S, V in [0, 255]); calibrated so that rendered fruit
# measure like the Laboro fruit (benchmarks/bench_sim_ripening.py; docs/RESULTS.md "Simulated ripening"),
# except the green: at Laboro's own green (hue 38, saturation 165) the shipped YOLACT (partly trained on
# the earlier uniform simulated fruit) found 0.57 of the green fruit-views of plants 7800..7805 (0.77 of
# those green under the uniform colours), so it is painted a little yellower and more saturated (0.68).
# The skin's mottling is kept faint: at about 4 times this amplitude (nearer the photos' within-fruit
# spread, which comes mostly from highlights and shading) the same segmenter found only 0.37.
# Per fruit the hue, saturation and value of every colour are shifted by the fruit's own draws.
RED_HSV = (4.5, 198.0, 178.0)  # the blossom end of a fully ripe fruit
BREAK_HSV = (15.0, 185.0, 200.0)  # colour just behind the front (tannish yellow-orange to pink)
GREEN_HSV = (33.0, 185.0, 185.0)  # mature green; immature fruit darker
HALO_HUE = 29.0  # the yellowish ring just ahead of the colour front
HALO_WIDTH = 0.25  # its width (area share)
PER_FRUIT_SD = {"h_red": 2.0, "h_green": 4.5, "s": 22.0, "v": 28.0}
#: The per-fruit hue draw is cut to this many standard deviations (a truncated normal): 3.6 below, a
#: green skin is painted hue 17, the break colour's, and an unripe fruit (plant 240, fruit 8: coloured
#: share 0.003) looked orange in every view and was picked as ripe (docs/RESULTS.md, section
#: "Simulator: green skin stays green"). About 1 % of the fruit draw beyond 2.5.
Z_HUE_MAX = 2.5
MOTTLE = {"hue": 0.8, "sat": 0.03, "val": 0.03}  # amplitude of the skin's mottling (hue units; relative S and V)
AGE_WIDTH = 0.45  # area share over which colour deepens from the front's break colour to full red
FRONT_NOISE = 0.07  # amplitude of the blotchy colour front (area-share units)


@dataclass(frozen=True)
class FruitColour:
    """One fruit's ripening state and colour draws (see the module doc)."""

    maturity: float  # in [0, 1]: 0 immature green, 1 fully red
    z_hue: float  # the fruit's standard-normal draws of hue (cut at +-Z_HUE_MAX), saturation and value
    z_sat: float
    z_val: float
    blossom_hue_drop: float  # OpenCV hue units lower at the blossom end than at the equator (1-6 = 2-12 degrees)
    shoulder: float  # 0..1: how strongly the shoulders stay green (variety trait)
    pattern_seed: int  # seeds the mottling and the shape of the colour front
    rot: float = 0.0  # 0 = sound; >0 rotten: share of the surface under dark brown patches


#: Where the colour front stands (area share from the blossom end) against maturity: below
#: maturity 0.08 the front is further back than the blotchiest outline reaches (no colour at all),
#: in the middle the coloured share is about the maturity, and at full maturity the front is past
#: the shoulders (1.25), so that only a fruit with strong green shoulders stays under 100 %.
FRONT_KNOTS = ((0.0, -0.3), (0.08, -0.06), (0.3, 0.27), (0.8, 0.79), (1.0, 1.25))


def front_position(maturity: float) -> float:
    """The colour front's position at ``maturity`` (:data:`FRONT_KNOTS`, piecewise linear)."""
    xs, ys = zip(*FRONT_KNOTS)
    return float(np.interp(float(np.clip(maturity, 0.0, 1.0)), xs, ys))


@functools.lru_cache(maxsize=64)
def _grid(radii_q: tuple[int, int, int], w: int, h: int):
    """Per texel: unit direction (h, w, 3), area weight (h, w), area share from the blossom end
    per row (h,) and the visible mask (h,), for an ellipsoid with semi-axes radii_q / 1e5 m."""
    a, b, c = (x / 1e5 for x in radii_q)
    th = (np.arange(h) + 0.5) * math.pi / h
    ph = (np.arange(w) + 0.5) * 2 * math.pi / w
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    # |dp/dtheta x dp/dphi| of p = (a sin t cos p, b sin t sin p, c cos t)
    st, ct, sp, cp = np.sin(T), np.cos(T), np.sin(P), np.cos(P)
    dA = st * np.sqrt((b * c * st * cp) ** 2 + (a * c * st * sp) ** 2 + (a * b * ct) ** 2)
    row_area = dA.sum(axis=1)
    # share of the surface between the blossom end (last row) and each row's middle
    below = np.cumsum(row_area[::-1])[::-1] - 0.5 * row_area
    q = below / row_area.sum()
    visible = th > CALYX_CAP_RAD
    return d, dA, q, visible


def _smooth_noise(rng: np.random.Generator, d: np.ndarray, freqs: tuple[float, float], k: int = 8) -> np.ndarray:
    """Zero-mean, unit-variance noise on the unit sphere at the directions ``d`` (..., 3): a sum of
    ``k`` plane waves in 3D with frequencies (cycles per radius) in ``freqs`` (no seam, no pole artefact)."""
    dirs = rng.normal(size=(k, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    kv = (dirs * (rng.uniform(*freqs, size=k) * 2 * math.pi)[:, None]).astype(np.float32)
    ph = rng.uniform(0, 2 * math.pi, size=k).astype(np.float32)
    # spelled out rather than a matrix product: BLAS threads crawl on a loaded machine
    phase = d[..., 0, None] * kv[:, 0] + d[..., 1, None] * kv[:, 1] + d[..., 2, None] * kv[:, 2] + ph
    return np.float32(math.sqrt(2.0 / k)) * np.sin(phase).sum(axis=-1)


@functools.lru_cache(maxsize=8)
def _coarse_dirs(w: int, h: int) -> np.ndarray:
    """Unit directions of a grid at half the texture's resolution, one column of wrap-around on each
    side (the noise is evaluated there and scaled up: it is smooth, and sin is the costly part)."""
    hc, wc = h // 2, w // 2
    th = (np.arange(hc) + 0.5) * math.pi / hc
    ph = (np.arange(-1, wc + 1) + 0.5) * 2 * math.pi / wc
    T, P = np.meshgrid(th, ph, indexing="ij")
    return np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).astype(np.float32)


def _noise_field(rng: np.random.Generator, w: int, h: int, freqs: tuple[float, float]) -> np.ndarray:
    coarse = _smooth_noise(rng, _coarse_dirs(w, h), freqs)
    wc = w // 2
    big = cv2.resize(coarse, (2 * (wc + 2), h), interpolation=cv2.INTER_LINEAR)
    return big[:, 2:2 + w]


def _pattern(colour: FruitColour, radii_m, w: int, h: int):
    """The fields the colour is painted from: area share from the blossom end, its noisy version,
    the front position, the mottling field and the shoulder weight (all (h, w)), and the stream."""
    radii_q = tuple(int(round(float(x) * 1e5)) for x in radii_m)
    _, _, q_row, _ = _grid(radii_q, w, h)
    rng = np.random.default_rng(np.random.SeedSequence([int(colour.pattern_seed), 0xF2C7]))
    q = np.broadcast_to(q_row[:, None].astype(np.float32), (h, w))
    blotch = _noise_field(rng, w, h, (0.6, 2.0))  # the front's irregular outline: streaks and blotches
    fleck = _noise_field(rng, w, h, (3.0, 7.0))  # mottling of the skin
    shoulder = colour.shoulder * np.clip((q - 0.72) / 0.2, 0.0, 1.0) ** 2
    # the outline is sharp at the blossom end (colour starts at the pole) and blotchier further up
    q_eff = q + FRONT_NOISE * np.clip(0.25 + q / 0.2, 0.0, 1.0) * (0.8 * blotch + 0.35 * fleck) + 0.22 * shoulder
    return q, q_eff, front_position(colour.maturity), fleck, shoulder, rng


def coloured_mask(colour: FruitColour, radii_m, w: int = TEXTURE_W, h: int = TEXTURE_H) -> np.ndarray:
    """The (h, w) bool mask of the texels of :func:`fruit_surface` that show colour (cheaper: no paint)."""
    _, q_eff, F, _, _, _ = _pattern(colour, radii_m, w, h)
    return q_eff < F


def fruit_surface(colour: FruitColour, radii_m, w: int = TEXTURE_W, h: int = TEXTURE_H) -> tuple[np.ndarray, np.ndarray]:
    """The fruit's texture (h, w, 3) uint8 RGB, row 0 at the calyx, and the (h, w) bool mask of the
    texels that show colour (the ripening colour, not green)."""
    q, q_eff, F, fleck, shoulder, rng = _pattern(colour, radii_m, w, h)
    fine = rng.normal(0.0, 1.0, size=(h, w)).astype(np.float32)  # skin grain, texel by texel
    coloured = q_eff < F
    age = np.clip((F - q_eff) / AGE_WIDTH, 0.0, 1.0) ** 0.8
    # coloured skin: from the break colour behind the front to red; redder at the blossom end
    h_red = RED_HSV[0] + PER_FRUIT_SD["h_red"] * colour.z_hue
    hue_c = BREAK_HSV[0] + (h_red - BREAK_HSV[0]) * age + colour.blossom_hue_drop * np.clip(q / 0.5, 0.0, 1.3)
    sat_c = BREAK_HSV[1] + (RED_HSV[1] - BREAK_HSV[1]) * age
    val_c = BREAK_HSV[2] + (RED_HSV[2] - BREAK_HSV[2]) * age
    # green skin: mature green is lighter; a yellowish halo just ahead of the front; darker shoulders
    m = float(np.clip(colour.maturity, 0.0, 1.0))
    h_green = GREEN_HSV[0] + PER_FRUIT_SD["h_green"] * colour.z_hue
    halo = np.clip(1.0 - (q_eff - F) / HALO_WIDTH, 0.0, 1.0) * (F > 0.0)
    # the green skin of a fruit that has begun to colour yellows as a whole (chlorophyll breaks down)
    yellowing = 0.35 * float(np.clip(F / 0.6, 0.0, 1.0))
    hue_g = h_green + (HALO_HUE - h_green) * np.maximum(0.7 * halo, yellowing)
    sat_g = GREEN_HSV[1] * (1.0 - 0.12 * halo) * (1.0 + 0.1 * shoulder)
    val_g = GREEN_HSV[2] * (0.9 + 0.14 * min(m / 0.3, 1.0)) * (1.0 + 0.12 * halo) * (1.0 - 0.12 * shoulder)
    hue = np.where(coloured, hue_c, hue_g) + MOTTLE["hue"] * fleck
    sat = np.where(coloured, sat_c, sat_g) + PER_FRUIT_SD["s"] * colour.z_sat
    val = np.where(coloured, val_c, val_g) + PER_FRUIT_SD["v"] * colour.z_val
    sat = sat * (1.0 + MOTTLE["sat"] * (fleck + 0.3 * fine))
    val = val * (1.0 + MOTTLE["val"] * (fleck + 0.3 * fine))
    if colour.rot > 0:  # rotten: dull the skin, then dark brown patches (blotches beyond a quantile)
        sat = sat * 0.65
        val = val * 0.75
        rot_noise = _noise_field(rng, w, h, (0.8, 2.5))
        patch = np.clip((rot_noise - np.quantile(rot_noise, 1.0 - colour.rot)) / 0.25, 0.0, 1.0)
        hue = hue + (14.0 - hue) * patch
        sat = sat + (150.0 - sat) * patch
        val = val * (1.0 - 0.6 * patch)
    hsv = np.stack([np.mod(hue, 180.0), np.clip(sat, 0, 255), np.clip(val, 0, 255)], axis=-1)
    rgb = cv2.cvtColor(np.round(hsv).astype(np.uint8).clip([0, 0, 0], [179, 255, 255]).astype(np.uint8), cv2.COLOR_HSV2RGB)
    return rgb, coloured


def mean_skin_rgb(colour: FruitColour, share: float) -> np.ndarray:
    """An RGB in [0, 1] standing for the whole fruit (one colour where one is wanted): the fruit's red
    and green skin mixed by its coloured share (the painted texture is what is rendered)."""
    red = np.array([RED_HSV[0] + PER_FRUIT_SD["h_red"] * colour.z_hue, RED_HSV[1], RED_HSV[2]])
    green = np.array([GREEN_HSV[0] + PER_FRUIT_SD["h_green"] * colour.z_hue, GREEN_HSV[1], GREEN_HSV[2]])
    hsv = np.stack([red, green]).clip([0, 0, 0], [179, 255, 255]).round().astype(np.uint8)[None]
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0].astype(np.float64) / 255.0
    return share * rgb[0] + (1.0 - share) * rgb[1]


def coloured_share(coloured: np.ndarray, radii_m) -> float:
    """Area-weighted share (0..1) of the visible surface (outside the calyx cap) that shows colour,
    for a mask from :func:`fruit_surface` of an ellipsoid with semi-axes ``radii_m``."""
    h, w = coloured.shape
    radii_q = tuple(int(round(float(x) * 1e5)) for x in radii_m)
    _, dA, _, visible = _grid(radii_q, w, h)
    wgt = dA * visible[:, None]
    return float((wgt * coloured).sum() / wgt.sum())


def laboro_class(share: float) -> str:
    """The Laboro Tomato class of a fruit whose coloured share is ``share``: ``ripe`` (fully ripened,
    >= 90 %), ``half_ripe`` (30-89 %) or ``unripe`` (green, < 30 %)."""
    if share >= LABORO_RIPE_SHARE:
        return "ripe"
    return "half_ripe" if share >= LABORO_HALF_RIPE_SHARE else "unripe"


def usda_stage(share: float) -> str:
    """The USDA colour stage (7 CFR 51.1860) of a coloured share: green (0 %), breakers (<= 10 %),
    turning (10-30 %), pink (30-60 %), light_red (60-90 %), red (> 90 %)."""
    if share < NO_COLOUR_SHARE:
        return "green"
    for name, upper in zip(USDA_STAGES[1:], _USDA_UPPER[1:]):
        if share <= upper:
            return name
    return "red"
