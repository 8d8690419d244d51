"""The crop's core (``colour_foliage_core_texture``): the centre of a box crop reads the fruit, not what the box caught at its rim."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.classification.features import (
    COLOUR_DIM,
    COLOUR_FOLIAGE_TEXTURE_DIM,
    CORE_MIN_PIXELS,
    FOLIAGE_DIM,
    FOLIAGE_SETS,
    core_mask,
    feature_dim,
    foliage_reference,
    fruit_features,
    instance_features,
)
from p2ag.types import Instances

CORE = "colour_foliage_core_texture"


def _disc(n: int = 32, r: float = 15.0) -> np.ndarray:
    yy, xx = np.mgrid[:n, :n]
    return (yy - (n - 1) / 2) ** 2 + (xx - (n - 1) / 2) ** 2 <= r**2


def test_core_of_a_disc_is_the_inner_disc() -> None:
    m = _disc()
    c = core_mask(m)
    assert c.dtype == bool and not (c & ~m).any()
    assert 0.25 < c.sum() / m.sum() < 0.5  # the disc of 0.6 the radius: 0.36 of the area
    yy, xx = np.nonzero(c)
    assert np.hypot(yy - 15.5, xx - 15.5).max() <= 0.7 * 15.0
    # a mask that touches the crop's border: the border counts as outside
    half = np.zeros((32, 32), bool)
    half[:, :16] = True
    assert not core_mask(half)[:, 0].any()


def test_tiny_and_empty_masks_fall_back() -> None:
    tiny = np.zeros((32, 32), bool)
    tiny[10:12, 10:12] = True
    assert np.array_equal(core_mask(tiny), tiny)
    assert CORE_MIN_PIXELS > 4
    assert not core_mask(np.zeros((32, 32), bool)).any()


def test_layout_extends_colour_foliage_texture() -> None:
    assert CORE in FOLIAGE_SETS
    assert feature_dim(CORE) == COLOUR_FOLIAGE_TEXTURE_DIM + FOLIAGE_DIM
    rgb = np.random.default_rng(1).integers(0, 256, (80, 100, 3), np.uint8)
    box = np.array([20.0, 15.0, 70.0, 60.0])
    ref = np.array([-0.3, -1.0])
    f = fruit_features(rgb, None, box, CORE, ref)
    old = fruit_features(rgb, None, box, "colour_foliage_texture", ref)
    assert f.shape == (feature_dim(CORE),) and np.array_equal(f[:COLOUR_FOLIAGE_TEXTURE_DIM], old)
    with pytest.raises(ValueError, match="foliage reference"):
        fruit_features(rgb, None, box, CORE)


def test_core_ignores_what_the_box_caught_at_its_rim() -> None:
    """A green fruit in a box whose rim holds a red neighbour: the core's colour is the green fruit's, the
    whole ellipse's is not."""
    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[:] = (60, 110, 50)  # leaves
    yy, xx = np.mgrid[:120, :160]
    green = (yy - 60) ** 2 + (xx - 80) ** 2 < 22**2
    red = ((yy - 60) ** 2 + (xx - 114) ** 2 < 16**2) & ~green
    rgb[green] = (110, 150, 70)
    rgb[red] = (200, 40, 30)
    box = np.array([[58.0, 38.0, 108.0, 82.0]])  # the green fruit's box, wide enough to catch part of the red one
    inst = Instances(np.zeros((1, 120, 160), bool), box.astype(np.float32), np.ones(1, np.float32))
    f = instance_features(rgb, inst, CORE)[0]
    ref = foliage_reference(rgb, [None], box)
    lin = lambda v: np.where(np.asarray(v) / 255 <= 0.04045, np.asarray(v) / 255 / 12.92, ((np.asarray(v) / 255 + 0.055) / 1.055) ** 2.4)  # noqa: E731
    green_rel = np.log(lin(110) / lin(150)) - ref[0]  # the green fruit's log(R/G) relative to the leaves
    whole, core = f[COLOUR_DIM : COLOUR_DIM + FOLIAGE_DIM], f[COLOUR_FOLIAGE_TEXTURE_DIM:]
    red_rows = slice(12 + 4 * 4, 12 + 6 * 4)  # joint histogram (after mean 2 + quantiles 10): relative log(R/G) above 1.5
    assert whole[red_rows].sum() > 0.02  # the rim's red neighbour shows over the whole ellipse
    assert core[red_rows].sum() == 0.0  # the core is the green fruit alone
    assert np.allclose(core[2:7], green_rel, atol=0.02)  # its log(R/G) quantiles are the green fruit's
    assert core[0] == pytest.approx(green_rel, abs=0.02) and whole[0] > core[0] + 0.05


def test_core_uses_exact_distances_and_is_the_same_every_time() -> None:
    # a full 9 x 9 crop: distances to the outside 1..5, threshold 0.4 x 5 = 2.0 exactly; the ring at
    # distance 2 is in, so the core is the inner 7 x 7 (OpenCV's float32 DIST_MASK_PRECISE put such
    # ties on either side from run to run)
    m = np.ones((9, 9), bool)
    want = np.zeros((9, 9), bool)
    want[1:-1, 1:-1] = True
    assert np.array_equal(core_mask(m), want)
    disc = _disc(32, 13.7)
    first = core_mask(disc)
    assert all(np.array_equal(core_mask(disc), first) for _ in range(20))
