import numpy as np
import pytest

from p2ag.colour import ILLUMINANTS, Illuminant, apply_illuminant, random_illuminant


def test_none_is_identity_and_gains_act_per_channel():
    rgb = np.random.default_rng(0).integers(0, 256, (5, 5, 3), dtype=np.uint8)
    assert np.array_equal(apply_illuminant(rgb, ILLUMINANTS["none"]), rgb)
    grey = np.full((2, 2, 3), 128, np.uint8)
    out = apply_illuminant(grey, ILLUMINANTS["led_purple"])
    r, g, b = out[0, 0].astype(int)
    assert r == 128 and g < 90 and 115 < b < 128  # red kept, green cut, blue nearly kept


def test_gain_of_half_in_linear_light():
    white = np.full((1, 1, 3), 255, np.uint8)
    out = apply_illuminant(white, Illuminant("half", (0.5, 0.5, 0.5)))
    assert int(out[0, 0, 0]) == 188  # sRGB of linear 0.5


def test_random_illuminant_is_seeded():
    a = random_illuminant(np.random.default_rng(3))
    b = random_illuminant(np.random.default_rng(3))
    assert a == b and all(g > 0 for g in a.gains)


def test_rejects_non_rgb():
    with pytest.raises(ValueError):
        apply_illuminant(np.zeros((4, 4), np.uint8), ILLUMINANTS["dim"])
