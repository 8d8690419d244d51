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


def _scene(seed: int = 0) -> np.ndarray:
    """A leafy background with some texture, and a red fruit disc in the middle."""
    rng = np.random.default_rng(seed)
    img = np.zeros((120, 160, 3), np.uint8)
    img[...] = np.clip(np.array([70, 120, 50]) + rng.normal(0, 18, (120, 160, 3)), 0, 255).astype(np.uint8)
    img[:20] = np.clip(np.array([170, 170, 160]) + rng.normal(0, 10, (20, 160, 3)), 0, 249).astype(np.uint8)
    yy, xx = np.mgrid[:120, :160]
    fruit = (yy - 70) ** 2 + (xx - 80) ** 2 < 25**2
    img[fruit] = (190, 40, 30)
    return img, fruit


@pytest.mark.parametrize("method", ["grey_world", "shades_of_grey", "white_patch", "leaf"])
def test_white_balance_undoes_a_cast(method):
    from p2ag.colour import white_balance

    img, fruit = _scene()
    plain = white_balance(img, method, fruit).astype(int)
    for name in ("led_purple", "warm_3000k", "dim"):
        cast = apply_illuminant(img, ILLUMINANTS[name])
        before = np.abs(cast.astype(int) - plain)[fruit].mean()
        after = np.abs(white_balance(cast, method, fruit).astype(int) - plain)[fruit].mean()
        assert after < 0.35 * before, (name, before, after)


def test_white_balance_edge_cases():
    from p2ag.colour import CANONICAL_LIGHT, WHITE_BALANCES, apply_gains, estimate_light, white_balance

    img, fruit = _scene(1)
    assert white_balance(img, "none") is img
    assert set(CANONICAL_LIGHT) == set(WHITE_BALANCES) - {"none", "shades_of_grey_leaf"}
    # all pixels excluded: too few to estimate, the image comes back unchanged
    assert estimate_light(img, "grey_world", np.ones(img.shape[:2], bool)) is None
    assert np.array_equal(white_balance(img, "grey_world", np.ones(img.shape[:2], bool)), img)
    # the estimate ignores the excluded fruit: painting the fruit another colour changes nothing
    other = img.copy()
    other[fruit] = (20, 20, 220)
    assert np.allclose(estimate_light(img, "leaf", fruit), estimate_light(other, "leaf", fruit))
    assert np.array_equal(apply_gains(img, np.ones(3)), img)
    with pytest.raises(ValueError):
        estimate_light(img, "retinex")
    with pytest.raises(ValueError):
        estimate_light(img, "grey_world", np.zeros((3, 3), bool))


def test_table_equals_the_per_pixel_formula():
    from p2ag.colour import _to_linear, _to_srgb

    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    for light in [*ILLUMINANTS.values(), *(random_illuminant(rng) for _ in range(4))]:
        lin = _to_linear(img) * np.asarray(light.gains, np.float32)
        if light.gamma != 1.0:
            lin = np.power(np.clip(lin, 0.0, 1.0), light.gamma)
        assert np.array_equal(apply_illuminant(img, light), _to_srgb(lin)), light


def test_narrow_band_led_loses_the_green_of_green_fruit_not_the_red_of_red_ones():
    from p2ag.colour import NARROW_BAND_LED

    # linear RGB of a green and a red tomato under white light, as sRGB patches
    lin = np.array([[[0.30, 0.40, 0.10], [0.60, 0.05, 0.03]]])
    srgb = np.rint(np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055) * 255).astype(np.uint8)
    out = apply_illuminant(srgb, NARROW_BAND_LED).astype(float)
    back = np.where(out / 255 <= 0.04045, out / 255 / 12.92, ((out / 255 + 0.055) / 1.055) ** 2.4)
    # the mix: R' = R - 0.15 G, G' = 0.15 R + 0.15 G + 0.2 B, B' = 0.07 R + B (no gains)
    expect = np.array([[0.30 - 0.06, 0.045 + 0.06 + 0.02, 0.021 + 0.10], [0.60 - 0.0075, 0.09 + 0.0075 + 0.006, 0.042 + 0.03]])
    assert np.allclose(back[0], expect, atol=0.004)
    green_rg, red_rg = np.log(back[0, :, 0] / back[0, :, 1])
    assert green_rg > 0.5 and red_rg > 1.6  # the green fruit now has more red than green; the red one stays red


def test_narrow_band_share_leaves_the_default_draws_alone():
    from p2ag.colour import narrow_band_led

    a = [random_illuminant(np.random.default_rng(7)) for _ in range(3)]
    b = [random_illuminant(np.random.default_rng(7), narrow_band_share=0.0) for _ in range(3)]
    assert a == b and all(x.mix is None for x in a)
    led = random_illuminant(np.random.default_rng(7), narrow_band_share=1.0)
    assert led.mix is not None and led.name == "narrow_band_led"
    c = narrow_band_led(np.random.default_rng(1))
    assert c == narrow_band_led(np.random.default_rng(1)) and 0.05 <= c.mix[1][1] <= 0.30


def _purple_scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The leafy scene of :func:`_scene`, its leaves reading blue-purple as under a narrow-band grow light
    (blue well above green; the bright top band stays near white)."""
    img, fruit = _scene(seed)
    leaves = np.ones(img.shape[:2], bool)
    leaves[:20] = False
    leaves &= ~fruit
    img[leaves] = np.clip(img[leaves].astype(int) * np.array([1.1, 0.7, 3.0]), 0, 249).astype(np.uint8)
    return img, fruit


def test_shades_of_grey_leaf_is_shades_of_grey_under_broadband_light():
    from p2ag.colour import CANONICAL_LIGHT, estimate_light, purple_weight, white_balance

    img, fruit = _scene(2)
    for name in ("none", "warm_3000k", "green_canopy", "dim"):
        cast = apply_illuminant(img, ILLUMINANTS[name])
        assert purple_weight(estimate_light(cast, "leaf", fruit)) == 0.0, name
        assert np.array_equal(white_balance(cast, "shades_of_grey_leaf", fruit), white_balance(cast, "shades_of_grey", fruit))
    assert purple_weight(None) == 0.0
    assert purple_weight(np.asarray(CANONICAL_LIGHT["leaf"])) == 0.0


def test_shades_of_grey_leaf_turns_to_the_leaf_balance_under_purple_foliage():
    from p2ag.colour import PURPLE_FOLIAGE, balance_gains, estimate_light, purple_weight, white_balance

    img, fruit = _purple_scene()
    leaf = estimate_light(img, "leaf", fruit)
    assert np.log(leaf[2] / leaf[1]) > PURPLE_FOLIAGE[1]  # the scene's foliage reads purple
    assert purple_weight(leaf) == 1.0
    assert np.allclose(balance_gains(img, "shades_of_grey_leaf", fruit), balance_gains(img, "leaf", fruit))
    assert np.array_equal(white_balance(img, "shades_of_grey_leaf", fruit), white_balance(img, "leaf", fruit))
    # balanced, the leaves read green again (blue below green), which shades_of_grey alone does not give
    for method, green in (("shades_of_grey_leaf", True), ("shades_of_grey", False)):
        out = white_balance(img, method, fruit)
        est = estimate_light(out, "leaf", fruit)
        assert (np.log(est[2] / est[1]) < -0.3) == green, method


def test_purple_weight_ramps_between_its_bounds():
    from p2ag.colour import PURPLE_FOLIAGE, balance_gains, purple_weight

    lo, hi = PURPLE_FOLIAGE
    mid = (lo + hi) / 2
    assert purple_weight(np.array([0.2, 0.2, 0.2 * np.exp(mid)])) == pytest.approx(0.5)
    assert purple_weight(np.array([0.2, 0.2, 0.2 * np.exp(lo - 0.01)])) == 0.0
    assert purple_weight(np.array([0.2, 0.2, 0.2 * np.exp(hi + 0.5)])) == 1.0
    img, fruit = _scene()
    assert balance_gains(img, "shades_of_grey_leaf", np.ones(img.shape[:2], bool)) is None  # nothing to estimate from


def test_purple_scene_weight_and_balance():
    from p2ag.colour import PURPLE_SCENE, balance_purple_scene, estimate_light, purple_scene_weight

    rng = np.random.default_rng(0)
    green = np.clip(rng.normal((70, 120, 50), 20, (64, 64, 3)), 0, 255).astype(np.uint8)
    purple = np.clip(rng.normal((170, 60, 200), 20, (64, 64, 3)), 0, 255).astype(np.uint8)
    assert purple_scene_weight(green) == 0.0 and balance_purple_scene(green) is green  # daylight passes untouched
    assert purple_scene_weight(purple) == 1.0
    est = estimate_light(purple, "grey_world")
    assert np.log(est[2] / est[1]) > PURPLE_SCENE[1]
    out = estimate_light(balance_purple_scene(purple), "grey_world")
    assert np.log(out[2] / out[1]) < PURPLE_SCENE[0]  # corrected towards the (green-over-blue) Laboro light
    # between the bounds: a partial weight
    lo, hi = PURPLE_SCENE
    mid = np.full((64, 64, 3), 128, np.uint8)
    w = purple_scene_weight(mid)  # grey: log(B/G) = 0 -> the lower bound
    assert w == pytest.approx(max(0.0, (0.0 - lo) / (hi - lo)), abs=1e-6)
