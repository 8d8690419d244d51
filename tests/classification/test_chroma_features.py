"""The light-invariant chromaticity features (``chroma_texture``, ``colour_chroma_texture``) on tiny synthetic crops."""

from __future__ import annotations

import numpy as np

from p2ag.classification.features import (
    CHROMA_DIM,
    CHROMA_EPS,
    COLOUR_DIM,
    HUE_BINS,
    TEXTURE_DIM,
    chroma_features,
    feature_dim,
    fruit_features,
)
from p2ag.colour import Illuminant, apply_illuminant


def _srgb(lin: np.ndarray) -> np.ndarray:
    lin = np.clip(lin, 0, 1)
    s = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * np.power(lin, 1 / 2.4) - 0.055)
    return np.rint(s * 255).astype(np.uint8)


def _fruit(lin_colour: tuple[float, float, float], size: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """A crop whose mask (a disc) holds one colour given in linear RGB, with a little texture."""
    yy, xx = np.mgrid[:size, :size]
    mask = (yy - size / 2 + 0.5) ** 2 + (xx - size / 2 + 0.5) ** 2 < (size / 2.5) ** 2
    shade = 0.85 + 0.15 * np.sin(xx / 3.0)[..., None]  # brightness varies, chromaticity does not
    crop = _srgb(np.asarray(lin_colour)[None, None, :] * shade)
    crop[~mask] = 128
    return crop, mask


def test_dimensions() -> None:
    crop, mask = _fruit((0.4, 0.05, 0.03))
    assert chroma_features(crop, mask).shape == (CHROMA_DIM,)
    assert feature_dim("chroma_texture") == CHROMA_DIM + TEXTURE_DIM
    assert feature_dim("colour_chroma_texture") == COLOUR_DIM + CHROMA_DIM + TEXTURE_DIM
    assert not chroma_features(crop, np.zeros_like(mask)).any()  # an empty mask: zeros, not NaN


def test_log_ratios_are_those_of_the_linear_colour() -> None:
    crop, mask = _fruit((0.40, 0.10, 0.05))
    f = chroma_features(crop, mask)
    # mean log(R/G), log(B/G): the shade scales R, G and B alike, so only uint8 rounding and the eps remain
    assert abs(f[0] - np.log((0.40 + CHROMA_EPS) / (0.10 + CHROMA_EPS))) < 0.03
    assert abs(f[1] - np.log((0.05 + CHROMA_EPS) / (0.10 + CHROMA_EPS))) < 0.03
    assert f[2] < 0.02 and f[3] < 0.02  # the brightness pattern leaves no spread in the ratios


def test_invariant_to_the_strength_of_the_light() -> None:
    crop, mask = _fruit((0.45, 0.20, 0.10))
    f = chroma_features(crop, mask)
    for k in (0.5, 0.7, 1.6):
        g = chroma_features(apply_illuminant(crop, Illuminant("k", (k, k, k))), mask)
        ratios = slice(0, 14)  # means, deviations, quantiles of the two log ratios
        assert np.abs(f[ratios] - g[ratios]).max() < 0.03, k
        assert np.abs(f[14:38] - g[14:38]).sum() < 0.05  # the joint histogram: (almost) no pixel changes cell


def test_a_per_channel_gain_shifts_the_log_ratios_by_its_log() -> None:
    crop, mask = _fruit((0.30, 0.25, 0.12))
    f = chroma_features(crop, mask)
    g = chroma_features(apply_illuminant(crop, Illuminant("cast", (1.0, 0.5, 0.8))), mask)
    assert abs((g[0] - f[0]) - np.log(1.0 / 0.5)) < 0.04
    assert abs((g[1] - f[1]) - np.log(0.8 / 0.5)) < 0.04


def test_near_grey_pixels_count_little_in_the_hue_histogram() -> None:
    red, mask = _fruit((0.40, 0.03, 0.03))
    pale, _ = _fruit((0.22, 0.20, 0.20))  # a faint red tint: its hue is red, its saturation small
    hue = slice(CHROMA_DIM - HUE_BINS, CHROMA_DIM)
    assert chroma_features(red, mask)[hue].sum() > 0.6  # its saturation, about 0.72, all in the first (red) bin
    assert chroma_features(red, mask)[hue][0] == chroma_features(red, mask)[hue].sum()
    assert chroma_features(pale, mask)[hue].sum() < 0.15


def test_combined_set_is_the_parts_side_by_side() -> None:
    rgb = np.full((40, 40, 3), 90, np.uint8)
    rgb[10:30, 10:30] = (190, 60, 40)
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    both = fruit_features(rgb, mask, None, "colour_chroma_texture")
    ct = fruit_features(rgb, mask, None, "colour_texture")
    ch = fruit_features(rgb, mask, None, "chroma_texture")
    assert np.array_equal(both[:COLOUR_DIM], ct[:COLOUR_DIM])
    assert np.array_equal(both[COLOUR_DIM:COLOUR_DIM + CHROMA_DIM], ch[:CHROMA_DIM])
    assert np.array_equal(both[-TEXTURE_DIM:], ct[-TEXTURE_DIM:])
