"""Scene illuminants: the fixed colour casts of the robustness benchmark and random casts for training.

A change of light is modelled the way colour constancy work usually does (von Kries): a gain per
channel applied in linear RGB, then an optional exposure gamma, back to sRGB. The fixed set names
the lights a harvester meets: warm and cool white, a green cast from the canopy, dim light, and
the magenta / pink of red+blue LED grow lights (strong red and blue, weak green).

A real LED grow light is not a cast: it emits two narrow bands (red near 660 nm, blue near 450 nm)
and almost no green, so a camera's green channel sees only what leaks into it from those two
bands, and a fruit's green reflectance (what makes an unripe tomato green) is mostly lost.  No
per-channel gain undoes that.  :func:`narrow_band_led` models it as a channel mix in linear RGB
(an :class:`Illuminant` with ``mix``): the green channel keeps a small share of its own signal plus
leaks from the red and blue channels; red and blue keep theirs, less what the narrow bands miss.
:data:`NARROW_BAND_LED` is a fixed light of that kind (the middle of the random ranges).

    from p2ag.colour import ILLUMINANTS, apply_illuminant, random_illuminant
    cast = apply_illuminant(rgb, ILLUMINANTS["led_purple"])
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from p2ag.errors import InputError


@dataclass(frozen=True)
class Illuminant:
    """Per-channel gains in linear RGB (R, G, B) and a gamma applied after them (1 = none).

    ``mix`` (a 3 x 3 matrix, rows = output R, G, B), when given, is applied to the linear RGB before
    the gains: a narrow-band light that mixes what the channels see (:func:`narrow_band_led`)."""

    name: str
    gains: tuple[float, float, float]
    gamma: float = 1.0
    mix: tuple[tuple[float, float, float], ...] | None = None


#: The fixed illuminants of the robustness benchmark (``none`` is the untouched image).
ILLUMINANTS: dict[str, Illuminant] = {
    i.name: i
    for i in (
        Illuminant("none", (1.0, 1.0, 1.0)),
        Illuminant("warm_3000k", (1.0, 0.78, 0.52)),
        Illuminant("cool_7500k", (0.78, 0.90, 1.0)),
        Illuminant("green_canopy", (0.80, 1.0, 0.78)),
        Illuminant("dim", (0.45, 0.45, 0.45), gamma=1.15),
        Illuminant("led_pink", (1.0, 0.62, 0.78)),
        Illuminant("led_purple", (1.0, 0.40, 0.95)),
    )
}

_LUT_TO_LINEAR = None


def illuminant_named(name: str) -> Illuminant:
    """The fixed illuminant called ``name`` (an :class:`InputError` naming the known ones otherwise)."""
    try:
        return ILLUMINANTS[name]
    except KeyError:
        raise InputError(f"unknown illuminant {name!r}; known: {', '.join(ILLUMINANTS)}") from None


def _to_linear(rgb: np.ndarray) -> np.ndarray:
    global _LUT_TO_LINEAR
    if _LUT_TO_LINEAR is None:
        c = np.arange(256, dtype=np.float64) / 255.0
        _LUT_TO_LINEAR = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)
    return _LUT_TO_LINEAR[rgb]


def _to_srgb(lin: np.ndarray) -> np.ndarray:
    lin = np.clip(lin, 0.0, 1.0)
    s = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * np.power(lin, 1 / 2.4) - 0.055)
    return np.clip(np.rint(s * 255.0), 0, 255).astype(np.uint8)


def apply_illuminant(rgb: np.ndarray, illuminant: Illuminant) -> np.ndarray:
    """The RGB uint8 image ``rgb`` (H, W, 3) as it would look under ``illuminant``."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an RGB uint8 image (H, W, 3), got {rgb.dtype} {rgb.shape}")
    if illuminant.mix is not None:
        return _apply_mixed(rgb, illuminant)
    if illuminant.gains == (1.0, 1.0, 1.0) and illuminant.gamma == 1.0:
        return rgb.copy()
    # every output value depends only on its channel and input value: one 256-entry table per
    # channel (the same float32 arithmetic as on the pixels themselves, at a fraction of the cost)
    lin = _to_linear(np.arange(256, dtype=np.uint8))[:, None] * np.asarray(illuminant.gains, np.float32)
    if illuminant.gamma != 1.0:
        lin = np.power(np.clip(lin, 0.0, 1.0), illuminant.gamma)
    return cv2.LUT(np.ascontiguousarray(rgb), np.ascontiguousarray(_to_srgb(lin).reshape(256, 1, 3)))


def _apply_mixed(rgb: np.ndarray, illuminant: Illuminant) -> np.ndarray:
    """:func:`apply_illuminant` for a light with a channel ``mix`` (per pixel, not a table)."""
    rgb = np.ascontiguousarray(rgb)
    lut = np.ascontiguousarray(np.repeat(_to_linear(np.arange(256, dtype=np.uint8))[:, None], 3, axis=1).reshape(256, 1, 3))
    lin = cv2.LUT(rgb, lut)  # float32 linear RGB
    m = np.asarray(illuminant.mix, np.float32) * np.asarray(illuminant.gains, np.float32)[:, None]
    out = cv2.transform(lin, m)
    np.clip(out, 0.0, 1.0, out=out)
    if illuminant.gamma != 1.0:
        cv2.pow(out, float(illuminant.gamma), out)
    # back to sRGB through a fine table (4096 steps in linear light: exact to the uint8 step but for the darkest)
    idx = (out * 4095.0 + 0.5).astype(np.int16)
    return _lut_to_srgb_fine()[idx]


_FINE_LUT = None


def _lut_to_srgb_fine() -> np.ndarray:
    global _FINE_LUT
    if _FINE_LUT is None:
        _FINE_LUT = _to_srgb(np.linspace(0.0, 1.0, 4096))
    return _FINE_LUT


def narrow_band_led(rng: np.random.Generator | None = None) -> Illuminant:
    """A red + blue narrow-band LED grow light (see the module docs); ``None``: :data:`NARROW_BAND_LED`.

    In linear RGB, before the light's own colour (``gains``: red 1, blue 0.5-1.5, green 0.6-1.4 of
    what is left, times an exposure):

    - green keeps 5-30 % of its own signal and gains 5-25 % of red's and 5-35 % of blue's (the camera's
      green filter sees the edges of both bands);
    - red loses 0-30 % of green's signal (the 660 nm band misses the orange-yellow part of a fruit's
      reflectance that a broad red filter sees under white light), blue gains 0-15 % of red's.
    """
    if rng is None:
        g_keep, g_r, g_b, r_g, b_r = 0.15, 0.15, 0.2, 0.15, 0.07
        gains = (1.0, 1.0, 1.0)
    else:
        g_keep, g_r, g_b = (float(rng.uniform(0.05, 0.30)), float(rng.uniform(0.05, 0.25)), float(rng.uniform(0.05, 0.35)))
        r_g, b_r = float(rng.uniform(0.0, 0.30)), float(rng.uniform(0.0, 0.15))
        exposure = float(np.exp(rng.uniform(np.log(0.5), np.log(1.5))))
        gains = (exposure, exposure * float(rng.uniform(0.6, 1.4)), exposure * float(rng.uniform(0.5, 1.5)))
    mix = ((1.0, -r_g, 0.0), (g_r, g_keep, g_b), (b_r, 0.0, 1.0))
    gamma = 1.0 if rng is None else float(rng.uniform(0.9, 1.1))
    return Illuminant("narrow_band_led", gains, gamma, mix)


NARROW_BAND_LED = narrow_band_led()
"""The fixed narrow-band LED light: the middle of :func:`narrow_band_led`'s ranges, no colour of its own
(a white balance divides a light's colour out; what it cannot undo is the mix)."""


def random_illuminant(rng: np.random.Generator, led_share: float = 0.3, narrow_band_share: float = 0.0) -> Illuminant:
    """A random light for training: mostly white-balance errors and exposure, ``led_share`` of the
    time a red+blue LED cast (green gain 0.3-0.75, blue 0.6-1.0), and ``narrow_band_share`` of the
    time (drawn first, only when it is above 0, so the default draws stay as they were) a
    narrow-band LED light (:func:`narrow_band_led`)."""
    if narrow_band_share > 0 and rng.random() < narrow_band_share:
        return narrow_band_led(rng)
    if rng.random() < led_share:
        gains = (1.0, float(rng.uniform(0.3, 0.75)), float(rng.uniform(0.6, 1.0)))
    else:
        temp = float(rng.uniform(-1.0, 1.0))  # warm (-) .. cool (+)
        r = 1.0 - 0.25 * max(temp, 0.0)
        b = 1.0 - 0.45 * max(-temp, 0.0)
        g = float(rng.uniform(0.85, 1.1))
        gains = (r, g, b)
    exposure = float(np.exp(rng.uniform(np.log(0.45), np.log(1.5))))
    gamma = float(rng.uniform(0.85, 1.2))
    return Illuminant("random", tuple(float(exposure * x) for x in gains), gamma)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- colour constancy
#
# A white balance estimates the scene's light from the pixels that are not fruit (leaves, stems,
# greenhouse) and divides it out (von Kries, in linear RGB), mapping the estimate onto the value
# the same estimator gives on a typical Laboro greenhouse photo under its own light
# (:data:`CANONICAL_LIGHT`): a photo taken in that light is left nearly as it is, one under a
# cast is brought back towards it.  Brightness is normalised too (the estimate's level), so a dim
# photo is brightened.  Methods:
#
# - ``grey_world``: the mean of the non-fruit pixels;
# - ``shades_of_grey``: their Minkowski p-norm mean (p = 6; Finlayson and Trezzi 2004), between the
#   mean and the maximum;
# - ``white_patch``: the mean of the brightest 2 % of them (clipped pixels left out);
# - ``leaf``: the median of the non-fruit pixels of middle brightness (the foliage that fills most
#   of a greenhouse photo): colour relative to the leaves' colour;
# - ``shades_of_grey_leaf``: ``shades_of_grey``, turning into ``leaf`` where the foliage itself reads
#   purple (robust to a red + blue LED grow light).  Under any broadband light leaves reflect less blue
#   than green: the ``leaf`` estimate of the untouched photo has log(B/G) below 0 on nearly every Laboro
#   and OK/NG photo (Laboro's median -0.9; docs/RESULTS.md has the maxima, all below the gate's start,
#   0.2).  Under a narrow-band grow light the foliage
#   reads blue-purple (log(B/G) up to +1.1 on the eight LED photos), a per-channel balance on the
#   brightest pixels (``shades_of_grey``) leaves the green fruit lavender, and the foliage is the
#   better reference.  The correction is ``shades_of_grey``'s gains times
#   ``(leaf's / shades_of_grey's) ** w`` in linear RGB, ``w`` rising from 0 to 1 as the foliage's
#   log(B/G) goes from :data:`PURPLE_FOLIAGE` ``[0]`` to ``[1]`` (:func:`purple_weight`): below it the
#   photo is balanced exactly as by ``shades_of_grey``.
#
# Pixels are sampled on a grid (every 4th row and column); those too dark (linear luminance
# < 0.004) or clipped (a channel >= 250) are left out.  With fewer than 64 pixels left the image
# is returned unchanged.

WHITE_BALANCES = ("none", "grey_world", "shades_of_grey", "white_patch", "leaf", "shades_of_grey_leaf")
ESTIMATORS = ("grey_world", "shades_of_grey", "white_patch", "leaf")
"""The light estimators of :func:`estimate_light` (``shades_of_grey_leaf`` combines two of them)."""
PURPLE_FOLIAGE = (0.2, 0.6)
"""log(B/G) of the untouched photo's foliage (the ``leaf`` estimate) where ``shades_of_grey_leaf`` starts
turning from ``shades_of_grey`` to ``leaf``, and where it is all ``leaf``."""
GRID_STRIDE = 4  # the light is estimated from every 4th row and column
_MIN_PIXELS = 64

#: The estimate of each method on the Laboro ``train`` photos (median over the photos, linear RGB,
#: fruit masks left out; 120 photos); ``benchmarks/bench_robustness.py --canonical`` measures them.
CANONICAL_LIGHT: dict[str, tuple[float, float, float]] = {
    "grey_world": (0.2258, 0.2561, 0.1507),
    "shades_of_grey": (0.4679, 0.4861, 0.4023),
    "white_patch": (0.7744, 0.7832, 0.6714),
    "leaf": (0.1981, 0.2384, 0.1011),
}


def _sample(rgb: np.ndarray, exclude: np.ndarray | None) -> np.ndarray:
    """Linear RGB (M, 3) of the usable non-excluded pixels on the sampling grid."""
    sub = np.ascontiguousarray(rgb[::GRID_STRIDE, ::GRID_STRIDE])
    keep = sub.max(axis=2) < 250
    if exclude is not None:
        ex = np.asarray(exclude, bool)
        if ex.shape == rgb.shape[:2]:
            ex = ex[::GRID_STRIDE, ::GRID_STRIDE]
        elif ex.shape != sub.shape[:2]:
            raise ValueError(f"exclude mask is {ex.shape} but the image is {rgb.shape[:2]} (grid {sub.shape[:2]})")
        keep &= ~ex
    lin = _to_linear(sub[keep])
    lum = lin @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    return lin[lum > 0.004]


def estimate_light(rgb: np.ndarray, method: str, exclude: np.ndarray | None = None) -> np.ndarray | None:
    """The scene light (linear RGB, 3 numbers) as ``method`` estimates it from the pixels of ``rgb``
    outside ``exclude`` (bool (H, W), e.g. the fruit, or the same on the sampling grid only:
    ``rgb[::GRID_STRIDE, ::GRID_STRIDE]``'s shape, cheaper to build); None when too few pixels are usable."""
    if method not in ESTIMATORS:
        raise ValueError(f"unknown light estimator {method!r}; known: {', '.join(ESTIMATORS)}")
    return _estimate(_sample(np.asarray(rgb), exclude), method)


def _estimate(px: np.ndarray, method: str) -> np.ndarray | None:
    """:func:`estimate_light` from the sampled pixels ``px`` (:func:`_sample`)."""
    if px.shape[0] < _MIN_PIXELS:
        return None
    if method == "grey_world":
        est = px.mean(axis=0)
    elif method == "shades_of_grey":
        est = np.power(np.power(px.astype(np.float64), 6).mean(axis=0), 1 / 6)
    elif method == "white_patch":
        lum = px.sum(axis=1)
        top = px[lum >= np.quantile(lum, 0.98)]
        est = top.mean(axis=0)
    else:
        lum = px.sum(axis=1)
        lo, hi = np.quantile(lum, (0.2, 0.9))
        mid = px[(lum >= lo) & (lum <= hi)]
        est = np.median(mid if mid.shape[0] >= _MIN_PIXELS else px, axis=0)
    est = np.asarray(est, np.float64)
    return est if np.all(est > 1e-4) else None


def apply_gains(rgb: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """``rgb`` (uint8) with every channel multiplied by ``gains`` in linear light (a per-channel
    look-up table: fast), clipped to white."""
    c = np.arange(256, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    lut = np.stack([_to_srgb(lin * float(g)) for g in np.asarray(gains, np.float64).reshape(3)], axis=1)  # (256, 3)
    return cv2.LUT(np.ascontiguousarray(rgb, np.uint8), np.ascontiguousarray(lut.reshape(256, 1, 3)))


def white_balance(rgb: np.ndarray, method: str, exclude: np.ndarray | None = None) -> np.ndarray:
    """``rgb`` (RGB uint8) corrected for its scene light by ``method`` (see :data:`WHITE_BALANCES`),
    the light estimated outside ``exclude``; ``none`` (or too few usable pixels) returns it as it is."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an RGB uint8 image (H, W, 3), got {rgb.dtype} {rgb.shape}")
    if method == "none":
        return rgb
    gains = balance_gains(rgb, method, exclude)
    return rgb if gains is None else apply_gains(rgb, gains)


def purple_weight(foliage: np.ndarray | None) -> float:
    """How far ``shades_of_grey_leaf`` goes towards the ``leaf`` balance (0..1) for a photo whose
    untouched foliage (the ``leaf`` estimate, linear RGB) is ``foliage``: 0 while its log(B/G) is at most
    :data:`PURPLE_FOLIAGE` ``[0]``, 1 from ``[1]`` on, linear between (0 without an estimate)."""
    if foliage is None:
        return 0.0
    bg = float(np.log(foliage[2] / foliage[1]))
    lo, hi = PURPLE_FOLIAGE
    return float(np.clip((bg - lo) / (hi - lo), 0.0, 1.0))


#: Grey-world log(B/G) of a whole scene (linear RGB) where :func:`balance_purple_scene` starts correcting
#: and where it corrects fully. A greenhouse under daylight or white light is greener than it is blue (the
#: Laboro train, val and extra-640 photos: at most -0.04; the simulator's views: at most 0.02); under purple
#: LED grow light the scene's mean turns blue over green (the plant-factory photos: -0.12 to 0.87).
PURPLE_SCENE = (0.0, 0.5)


def purple_scene_weight(rgb: np.ndarray) -> float:
    """0..1: how purple ``rgb``'s light is, by its grey-world log(B/G) between :data:`PURPLE_SCENE`'s
    bounds (0 below the first, 1 above the second, linear between; 0 without an estimate)."""
    est = estimate_light(rgb, "grey_world")
    if est is None:
        return 0.0
    lo, hi = PURPLE_SCENE
    return float(np.clip((np.log(est[2] / est[1]) - lo) / (hi - lo), 0.0, 1.0))


def balance_purple_scene(rgb: np.ndarray) -> np.ndarray:
    """``rgb`` (RGB uint8) as it is, unless its light is purple (:func:`purple_scene_weight` > 0): then
    corrected towards the Laboro photos' light by the grey-world gains raised to that weight."""
    w = purple_scene_weight(rgb)
    if w == 0.0:
        return rgb
    gains = balance_gains(rgb, "grey_world")
    return rgb if gains is None else apply_gains(rgb, gains ** w)


def balance_gains(rgb: np.ndarray, method: str, exclude: np.ndarray | None = None) -> np.ndarray | None:
    """The per-channel linear gains (3,) with which ``method`` (of :data:`WHITE_BALANCES` but ``none``)
    corrects ``rgb``, the light estimated outside ``exclude``; None where too few pixels are usable."""
    if method == "shades_of_grey_leaf":
        px = _sample(np.asarray(rgb), exclude)  # one sample for both estimates
        sog = _estimate(px, "shades_of_grey")
        if sog is None:
            return None
        g_sog = np.asarray(CANONICAL_LIGHT["shades_of_grey"]) / sog
        leaf = _estimate(px, "leaf")
        w = purple_weight(leaf)
        if w == 0.0:
            return g_sog
        g_leaf = np.asarray(CANONICAL_LIGHT["leaf"]) / leaf
        return g_sog * (g_leaf / g_sog) ** w
    est = estimate_light(rgb, method, exclude)
    return None if est is None else np.asarray(CANONICAL_LIGHT[method]) / est
