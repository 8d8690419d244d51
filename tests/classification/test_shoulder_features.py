"""The shoulder band (``colour_shoulder_texture``): the top of the mask, where a hanging tomato colours last."""

from __future__ import annotations

import numpy as np

from p2ag.classification.features import (
    COLOUR_TEXTURE_DIM,
    FEATURE_SETS,
    SHOULDER_DIM,
    feature_dim,
    fruit_features,
    shoulder_band,
    shoulder_features,
)

SET = "colour_shoulder_texture"


def test_band_is_the_top_rows_of_the_mask() -> None:
    m = np.zeros((20, 20), bool)
    m[5:15, 4:12] = True  # 10 rows: the band is the top ceil(0.3 * 10) = 3
    b = shoulder_band(m)
    assert np.array_equal(np.flatnonzero(b.any(axis=1)), [5, 6, 7])
    assert np.array_equal(b[5:8], m[5:8]) and not (b & ~m).any()
    one = np.zeros((20, 20), bool)
    one[9, 3:6] = True  # a one-row mask is its own band
    assert np.array_equal(shoulder_band(one), one)
    assert not shoulder_band(np.zeros((20, 20), bool)).any()


def test_green_shoulders_against_a_red_top() -> None:
    m = np.zeros((40, 40), bool)
    m[:, 5:35] = True  # 40 rows: band = rows 0..11
    red = np.zeros((40, 40, 3), np.uint8)
    red[:] = (200, 30, 20)  # OpenCV hue 2
    green = red.copy()
    green[:12] = (90, 170, 40)  # hue 45: yellow-green, the band only
    f_red, f_green = shoulder_features(red, m), shoulder_features(green, m)
    assert f_red.shape == (SHOULDER_DIM,) and f_red.dtype == np.float32
    assert f_red[0] == np.float32(12 / 40) and f_green[0] == np.float32(12 / 40)  # the band's share of the mask
    assert f_red[1] == 0.0 and f_green[1] == 1.0  # yellow-to-green share of the band
    assert f_red[2] == 0.0 and f_green[2] == 0.0  # orange share
    assert np.all(f_red[-2:] == 0.0)  # a uniform fruit: the band is the whole mask's colour
    assert f_green[-2] < 0 and f_green[-1] > 0  # greener shoulders: lower a, larger shifted hue than the mask's median
    assert not shoulder_features(red, np.zeros((40, 40), bool)).any()


def test_layout_extends_colour_texture() -> None:
    assert SET in FEATURE_SETS and feature_dim(SET) == COLOUR_TEXTURE_DIM + SHOULDER_DIM == 141
    rgb = np.random.default_rng(3).integers(0, 256, (80, 100, 3), np.uint8)
    mask = np.zeros((80, 100), bool)
    mask[15:60, 20:70] = True
    f = fruit_features(rgb, mask, None, SET)
    assert f.shape == (141,)
    assert np.array_equal(f[:COLOUR_TEXTURE_DIM], fruit_features(rgb, mask, None, "colour_texture"))
