"""Colour relative to the photo's own foliage (``colour_foliage_texture``) on small synthetic photos."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.classification.features import (
    CHROMA_EPS,
    COLOUR_DIM,
    FOLIAGE_DIM,
    RG_BINS,
    BG_BINS,
    TEXTURE_DIM,
    feature_dim,
    foliage_features,
    foliage_reference,
    fruit_features,
    instance_features,
)
from p2ag.colour import CANONICAL_LIGHT, Illuminant, apply_illuminant
from p2ag.types import Instances



def _lin(v: int) -> float:
    c = v / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def _photo(fruit=(200, 60, 40), leaf=(70, 130, 50)) -> tuple[np.ndarray, Instances]:
    rgb = np.zeros((96, 128, 3), np.uint8)
    rgb[:] = leaf
    yy, xx = np.mgrid[:96, :128]
    mask = (yy - 48) ** 2 + (xx - 64) ** 2 < 20**2
    rgb[mask] = fruit
    return rgb, Instances.from_masks(mask[None])


def test_dimensions_and_order() -> None:
    assert FOLIAGE_DIM == 36
    assert feature_dim("colour_foliage_texture") == COLOUR_DIM + FOLIAGE_DIM + TEXTURE_DIM
    rgb, inst = _photo()
    ref = foliage_reference(rgb, inst.masks)
    f = fruit_features(rgb, inst.masks[0], None, "colour_foliage_texture", ref)
    ct = fruit_features(rgb, inst.masks[0], None, "colour_texture")
    assert np.array_equal(f[:COLOUR_DIM], ct[:COLOUR_DIM]) and np.array_equal(f[-TEXTURE_DIM:], ct[-TEXTURE_DIM:])
    with pytest.raises(ValueError, match="foliage reference"):
        fruit_features(rgb, inst.masks[0], None, "colour_foliage_texture")


def test_a_known_crop() -> None:
    """A one-colour fruit on one-colour leaves: every number follows from the two colours."""
    rgb, inst = _photo(fruit=(200, 60, 40), leaf=(70, 130, 50))
    ref = foliage_reference(rgb, inst.masks)
    assert ref == pytest.approx([np.log(_lin(70) / _lin(130)), np.log(_lin(50) / _lin(130))], abs=1e-6)
    crop = np.full((32, 32, 3), (200, 60, 40), np.uint8)
    mask = np.ones((32, 32), bool)
    f = foliage_features(crop, mask, ref)
    rel_rg = np.log((_lin(200) + CHROMA_EPS) / (_lin(60) + CHROMA_EPS)) - ref[0]
    rel_bg = np.log((_lin(40) + CHROMA_EPS) / (_lin(60) + CHROMA_EPS)) - ref[1]
    assert f[0] == pytest.approx(rel_rg, abs=1e-5) and f[1] == pytest.approx(rel_bg, abs=1e-5)
    assert np.allclose(f[2:7], rel_rg, atol=1e-5) and np.allclose(f[7:12], rel_bg, atol=1e-5)  # the quantiles
    # rel_rg = 3.84 (above the range: last row), rel_bg = 1.24 ((1.24 + 2.5) / 4 * 4 = 3.7: column 3)
    joint = f[12:].reshape(RG_BINS, BG_BINS)
    assert joint[RG_BINS - 1, 3] == 1.0 and joint.sum() == 1.0
    assert not foliage_features(crop, np.zeros_like(mask), ref).any()  # an empty mask: zeros, not NaN


def test_a_per_channel_light_cancels_out() -> None:
    """A light that scales each channel (on fruit and leaves alike) leaves the relative colour as it was."""
    rgb, inst = _photo(fruit=(150, 120, 60), leaf=(70, 130, 50))
    f = instance_features(rgb, inst, "colour_foliage_texture")[0, COLOUR_DIM:COLOUR_DIM + 12]
    cast = apply_illuminant(rgb, Illuminant("purple", (1.0, 0.4, 0.95)))
    g = instance_features(cast, inst, "colour_foliage_texture")[0, COLOUR_DIM:COLOUR_DIM + 12]
    assert np.abs(f - g).max() < 0.06  # uint8 rounding and the eps of dark pixels
    # while the fruit's own log(R/G) moves by log(1 / 0.4)
    assert abs(np.log(_lin(cast[48, 64, 0]) / _lin(cast[48, 64, 1])) - np.log(_lin(150) / _lin(120)) - np.log(2.5)) < 0.03


def test_no_foliage_falls_back_to_the_canonical_leaf() -> None:
    rgb, inst = _photo()
    all_fruit = np.ones((1,) + rgb.shape[:2], bool)
    leaf = CANONICAL_LIGHT["leaf"]
    assert foliage_reference(rgb, all_fruit) == pytest.approx([np.log(leaf[0] / leaf[1]), np.log(leaf[2] / leaf[1])])
