"""Scene illuminants: the fixed colour casts of the robustness benchmark and random casts for training.

A change of light is modelled the way colour constancy work usually does (von Kries): a gain per
channel applied in linear RGB, then an optional exposure gamma, back to sRGB. The fixed set names
the lights a harvester meets: warm and cool white, a green cast from the canopy, dim light, and
the magenta / pink of red+blue LED grow lights (strong red and blue, weak green).

    from p2ag.colour import ILLUMINANTS, apply_illuminant, random_illuminant
    cast = apply_illuminant(rgb, ILLUMINANTS["led_purple"])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from p2ag.errors import InputError


@dataclass(frozen=True)
class Illuminant:
    """Per-channel gains in linear RGB (R, G, B) and a gamma applied after them (1 = none)."""

    name: str
    gains: tuple[float, float, float]
    gamma: float = 1.0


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
    if illuminant.gains == (1.0, 1.0, 1.0) and illuminant.gamma == 1.0:
        return rgb.copy()
    lin = _to_linear(rgb) * np.asarray(illuminant.gains, np.float32)
    if illuminant.gamma != 1.0:
        lin = np.power(np.clip(lin, 0.0, 1.0), illuminant.gamma)
    return _to_srgb(lin)


def random_illuminant(rng: np.random.Generator, led_share: float = 0.3) -> Illuminant:
    """A random light for training: mostly white-balance errors and exposure, ``led_share`` of the
    time a red+blue LED cast (green gain 0.3-0.75, blue 0.6-1.0)."""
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
