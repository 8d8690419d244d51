"""Crop extraction and the two feature sets, on hand-made images."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.classification.features import (
    BACKGROUND,
    COLOUR_DIM,
    HUE_BINS,
    SAT_BINS,
    VAL_BINS,
    colour_features,
    feature_dim,
    fruit_features,
    instance_features,
    masked_crop,
)
from p2ag.types import Instances

RED = (200, 20, 40)


def _image_with_rect() -> tuple[np.ndarray, np.ndarray]:
    """10x10 image: noise everywhere, a RED 4-wide x 2-tall rectangle (cols 2..5, rows 3..4) as the mask."""
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (10, 10, 3), dtype=np.uint8)
    mask = np.zeros((10, 10), bool)
    mask[3:5, 2:6] = True
    rgb[mask] = RED
    return rgb, mask


def test_masked_crop_exact_no_resize() -> None:
    rgb, mask = _image_with_rect()
    crop, cmask = masked_crop(rgb, mask, None, size=4)
    # square of side 4 about the box centre: rows 2..5, cols 2..5; mask rows are 1 and 2 of it
    expected = np.full((4, 4, 3), BACKGROUND, np.uint8)
    expected[1:3] = RED
    assert crop.dtype == np.uint8 and crop.shape == (4, 4, 3)
    np.testing.assert_array_equal(crop, expected)
    np.testing.assert_array_equal(cmask, expected[..., 0] == RED[0])


def test_raw_features_downsized_average() -> None:
    rgb, mask = _image_with_rect()
    f = fruit_features(rgb, mask, None, "raw16")
    assert f.shape == (feature_dim("raw16"),) == (768,) and f.dtype == np.float32
    # at size 2 each output pixel is the mean of a 2x2 block: half grey, half red
    crop, _ = masked_crop(rgb, mask, None, size=2)
    mix = [(RED[c] + BACKGROUND) // 2 for c in range(3)]  # exact: (200+128)/2=164, 74, 84
    np.testing.assert_array_equal(crop, np.array([[mix, mix], [mix, mix]], np.uint8))


def test_background_outside_mask_is_neutral() -> None:
    rgb, mask = _image_with_rect()
    f = fruit_features(rgb, mask, None, "raw16").reshape(16, 16, 3)
    # the top and bottom quarters of the square are outside the mask (a 4 px square is
    # enlarged to 16 with linear interpolation, so only the outer two rows are pure grey)
    np.testing.assert_allclose(f[:2], BACKGROUND / 255.0, atol=1e-6)
    np.testing.assert_allclose(f[14:], BACKGROUND / 255.0, atol=1e-6)
    # the middle is the fruit's colour
    np.testing.assert_allclose(f[8, 8], np.array(RED) / 255.0, atol=1e-6)


def test_colour_features_of_pure_red() -> None:
    crop = np.zeros((8, 8, 3), np.uint8)
    crop[...] = (255, 0, 0)
    cmask = np.ones((8, 8), bool)
    cmask[0] = False
    crop[0] = (0, 255, 0)  # outside the mask: must not count
    f = colour_features(crop, cmask)
    assert f.shape == (COLOUR_DIM,)
    hue, sat, val = f[:HUE_BINS], f[HUE_BINS : HUE_BINS + SAT_BINS], f[HUE_BINS + SAT_BINS : HUE_BINS + SAT_BINS + VAL_BINS]
    assert hue[0] == pytest.approx(1.0) and hue[1:].sum() == 0
    assert sat[-1] == pytest.approx(1.0) and val[-1] == pytest.approx(1.0)
    o = HUE_BINS + SAT_BINS + VAL_BINS
    np.testing.assert_allclose(f[o + 3 : o + 6], 0.0, atol=1e-6)  # Lab std of one colour
    assert f[o + 6] == pytest.approx(1.0) and f[o + 7] == pytest.approx(0.0, abs=1e-6)  # cos, sin of hue 0


def test_colour_features_tell_red_from_green() -> None:
    cm = np.ones((8, 8), bool)
    red = colour_features(np.full((8, 8, 3), (220, 30, 30), np.uint8), cm)
    green = colour_features(np.full((8, 8, 3), (60, 180, 40), np.uint8), cm)
    o = HUE_BINS + SAT_BINS + VAL_BINS
    assert red[o + 1] > green[o + 1]  # Lab a (red-green axis) mean


def test_box_without_mask_uses_inscribed_ellipse() -> None:
    rgb = np.zeros((20, 20, 3), np.uint8)
    rgb[...] = (10, 200, 10)
    crop, cmask = masked_crop(rgb, None, np.array([0, 0, 20, 20], np.float32), size=20)
    assert not cmask[0, 0] and not cmask[19, 19] and cmask[10, 10]
    np.testing.assert_array_equal(crop[0, 0], [BACKGROUND] * 3)
    np.testing.assert_array_equal(crop[10, 10], [10, 200, 10])


@pytest.mark.parametrize("fs", ["raw16", "colour"])
def test_empty_mask_and_empty_box_do_not_crash(fs: str) -> None:
    rgb = np.full((12, 12, 3), 50, np.uint8)
    empty = np.zeros((12, 12), bool)
    f = fruit_features(rgb, empty, np.zeros(4, np.float32), fs)
    assert f.shape == (feature_dim(fs),) and np.all(np.isfinite(f))
    # empty mask but a usable box: the box is used
    f2 = fruit_features(rgb, empty, np.array([2, 2, 8, 8], np.float32), fs)
    assert np.all(np.isfinite(f2))
    # a box wholly outside the image
    f3 = fruit_features(rgb, None, np.array([30, 30, 40, 40], np.float32), fs)
    assert np.all(np.isfinite(f3))


def test_crop_at_image_edge_pads_with_background() -> None:
    rgb = np.full((10, 10, 3), 250, np.uint8)
    mask = np.zeros((10, 10), bool)
    mask[0:2, 0:6] = True  # wide, at the top edge: the square reaches above the image
    crop, cmask = masked_crop(rgb, mask, None, size=6)
    assert cmask.sum() == 12
    assert (crop[cmask] == 250).all() and (crop[~cmask] == BACKGROUND).all()


def test_instance_features_shapes() -> None:
    rgb, mask = _image_with_rect()
    inst = Instances(np.stack([mask, np.zeros_like(mask)]), np.array([[2, 3, 6, 5], [0, 0, 0, 0]], np.float32), np.ones(2))
    X = instance_features(rgb, inst, "raw16")
    assert X.shape == (2, 768)
    assert instance_features(rgb, Instances.empty(10, 10), "colour").shape == (0, COLOUR_DIM)


def test_coloured_pixel_share_counts_red_to_orange_pixels_of_the_mask_only() -> None:
    """5 x 5 image: red, orange, yellow, green and magenta-red columns; the mask leaves out the last row."""
    from p2ag.classification.features import coloured_pixel_share

    rgb = np.zeros((5, 5, 3), np.uint8)
    rgb[:, 0] = (220, 20, 20)  # hue 0: red
    rgb[:, 1] = (230, 120, 20)  # hue 14: orange
    rgb[:, 2] = (220, 220, 20)  # hue 30: yellow, not yet coloured
    rgb[:, 3] = (40, 200, 40)  # hue 60: green
    rgb[:, 4] = (220, 20, 60)  # hue 173: a red past magenta
    mask = np.ones((5, 5), bool)
    mask[4] = False
    rgb[4] = (20, 200, 20)  # outside the mask: does not count
    assert coloured_pixel_share(rgb, mask) == pytest.approx(3 / 5)
    assert coloured_pixel_share(rgb, mask, np.array([0, 0, 5, 4], np.float32)) == pytest.approx(3 / 5)  # its box given
    only_green = np.zeros((5, 5), bool)
    only_green[1:3, 3] = True
    assert coloured_pixel_share(rgb, only_green) == 0.0
    assert coloured_pixel_share(rgb, np.zeros((5, 5), bool)) is None


def test_coloured_pixels_samples_the_mask_evenly_with_each_pixels_colour() -> None:
    """The same 5 x 5 columns: the sample keeps (column, row), the HSV and whether each pixel is red."""
    from p2ag.classification.features import coloured_pixels

    rgb = np.zeros((5, 5, 3), np.uint8)
    rgb[:, 0] = (220, 20, 20)  # red
    rgb[:, 3] = (40, 200, 40)  # green
    mask = np.zeros((5, 5), bool)
    mask[1:4, 0] = mask[1:4, 3] = True  # 6 pixels, 3 red
    share, sample = coloured_pixels(rgb, mask)
    assert share == pytest.approx(0.5)
    assert sample.uv.tolist() == [[0, 1], [3, 1], [0, 2], [3, 2], [0, 3], [3, 3]]  # row-major, (u, v)
    assert sample.red.tolist() == [True, False] * 3
    assert sample.hsv[0, 0] == 0 and sample.hsv[1, 0] == 60
    share2, few = coloured_pixels(rgb, mask, max_sample=3)  # every 2nd pixel
    assert share2 == share and few.uv.tolist() == [[0, 1], [0, 2], [0, 3]]
    assert coloured_pixels(rgb, mask, max_sample=0) == (0.5, None)


def test_dark_skin_share_counts_the_skin_pixels_under_four_tenths_of_the_lit_skin() -> None:
    """20 lit red pixels (value 200), 5 dark brown ones (value 50: a rotten patch), 10 sepal-green ones (hue 50,
    not skin): 5 of the 25 skin pixels are dark; the lit value is the skin's 90th percentile, 200, so 79 is dark
    (under 80) and 81 is not; a sample of fewer than 10 skin pixels has no share."""
    from p2ag.classification.features import dark_skin_share, skin_pixels
    from p2ag.types import PixelColourSample

    def sample(rows):
        hsv = np.array(rows, np.uint8)
        return PixelColourSample(uv=np.zeros((len(hsv), 2), np.float32), hsv=hsv, red=hsv[:, 0] < 22)

    rows = [(3, 210, 200)] * 20 + [(12, 150, 50)] * 5 + [(50, 200, 90)] * 10
    assert skin_pixels(np.array(rows, np.uint8)).tolist() == [True] * 25 + [False] * 10
    assert dark_skin_share(sample(rows)) == pytest.approx(5 / 25)
    assert dark_skin_share(sample([(3, 210, 200)] * 20 + [(175, 200, 79)] * 5)) == pytest.approx(5 / 25)  # hue past 165: red
    assert dark_skin_share(sample([(3, 210, 200)] * 20 + [(3, 210, 81)] * 5)) == 0.0
    assert dark_skin_share(sample([(3, 40, 30)] * 20 + [(3, 210, 200)] * 9)) is None  # grey is not skin: 9 left
    assert dark_skin_share(None) is None
