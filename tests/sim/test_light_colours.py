"""``p2ag simulate --light-colours``: a coloured light per plant, the scene otherwise unchanged."""

from __future__ import annotations

import math

import numpy as np


def test_light_colour_draw_is_seeded_and_covers_led():
    from p2ag.sim.scene import LIGHT_COLOURS, draw_light_colour

    draws = [draw_light_colour(s) for s in range(60)]
    assert draw_light_colour(7)[0] == draws[7][0] and np.array_equal(draw_light_colour(7)[1], draws[7][1])
    names = {d[0] for d in draws}
    assert names == set(LIGHT_COLOURS)
    for name, gains, intensity in draws:
        assert gains.max() == 1.0 and gains.min() > 0 and 0.5 < intensity < 1.5
        if name == "led_magenta":
            assert gains[1] < 0.5 * min(gains[0], gains[2])  # red + blue, little green


def test_light_colours_change_only_the_light(small_camera):
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld, draw_light_colour

    seed = next(s for s in range(100) if draw_light_colour(s)[0] == "led_magenta")
    plant = generate_plant(3)
    means, lights = [], []
    for on in (False, True):
        w = SimWorld(plant, seed, neighbours=False, max_size=(160, 120), light_colours=on)
        try:
            vp = quarter_sphere_viewpoints(plant.centroid_base_m, radius=0.4)[1]
            assert w.move_camera_to(vp.T_base_cam).ok
            rr = w.render(small_camera, camera_effects=False)
            means.append(rr.rgb.reshape(-1, 3).astype(float).mean(0))
            lights.append(w.lighting)
        finally:
            w.close()
    plain, led = lights
    assert "light_colour" not in plain and led["light_colour"] == "led_magenta"
    for k in ("sun_dir", "sun_rgb", "ambient", "fill"):  # the scene's own draws are the same
        assert np.allclose(plain[k], led[k])
    r0, g0, b0 = means[0]
    r1, g1, b1 = means[1]
    assert g1 / r1 < 0.8 * g0 / r0 and g1 / b1 < 0.8 * g0 / b0
    assert math.isfinite(r1)
