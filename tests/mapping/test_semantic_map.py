"""Association and fusion on hand-made observations: no simulator involved."""

from __future__ import annotations

import json

import numpy as np

from p2ag.geometry.transforms import look_at
from p2ag.mapping.semantic_map import SemanticMap
from p2ag.types import CameraIntrinsics, FruitObservation

CAM = CameraIntrinsics.from_fov(640, 480, np.deg2rad(58))
RIPE = {"ripe": 0.9, "half_ripe": 0.05, "unripe": 0.03, "rotten": 0.02}
UNRIPE = {"ripe": 0.05, "half_ripe": 0.1, "unripe": 0.8, "rotten": 0.05}


def observe(oid, view, T_base_cam, center, radius, rng, probs=RIPE, noise=0.0008, n=300):
    """The observation a camera at T_base_cam would make of a sphere (visible cap points)."""
    eye = T_base_cam[:3, 3]
    to_cam = eye - center
    to_cam /= np.linalg.norm(to_cam)
    pts = []
    while len(pts) < n:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if d @ to_cam > 0.3:
            pts.append(center + radius * d)
    P = np.array(pts) + rng.normal(scale=noise, size=(n, 3))
    surface = center + radius * to_cam
    depth = float(np.linalg.norm(surface - eye))
    area = np.pi * (CAM.fx * radius / (depth + radius)) ** 2
    return FruitObservation(id=oid, view=view, bbox_xyxy=np.zeros(4), score=0.9, area_px=area, centroid_px=np.zeros(2),
                            depth_m=depth, depth_source="centroid", valid_depth_px=int(area), xyz_base_m=surface,
                            width_m=2 * radius * 0.97, points_base_m=P, label=max(probs, key=probs.get), label_probs=probs)


def views_around(target):
    out = {}
    for name, eye in {"left": [0.15, 0.3, 0.8], "centre": [0.15, 0.0, 0.8], "right": [0.15, -0.3, 0.8], "top": [0.2, 0.0, 1.15]}.items():
        out[name] = look_at(np.array(eye), target)
    return out


def test_one_fruit_seen_in_four_views_becomes_one():
    rng = np.random.default_rng(1)
    c = np.array([0.55, 0.02, 0.82])
    m = SemanticMap()
    for name, T in views_around(c).items():
        m.add(name, [observe(0, name, T, c, 0.03, rng)], T_base_cam=T, camera=CAM)
    fruits = m.fruits()
    assert len(fruits) == 1
    f = fruits[0]
    assert f.views == ["centre", "left", "right", "top"]
    assert np.linalg.norm(f.center_base_m - c) < 0.003
    assert abs(f.radius_m - 0.03) < 0.003
    assert f.label == "ripe" and abs(sum(f.label_probs.values()) - 1) < 1e-6
    assert f.visibility is not None and f.visibility > 0.5


def test_two_touching_fruits_stay_two_and_do_not_swap():
    rng = np.random.default_rng(2)
    a = np.array([0.55, 0.0, 0.82])
    b = a + np.array([0.0, 0.058, 0.0])  # radii 0.03 + 0.028: touching
    m = SemanticMap()
    for name, T in views_around((a + b) / 2).items():
        obs = [observe(0, name, T, a, 0.03, rng, RIPE), observe(1, name, T, b, 0.028, rng, UNRIPE)]
        if name == "right":
            obs = obs[::-1]  # order within a view must not matter
        m.add(name, obs, T_base_cam=T, camera=CAM)
    fruits = m.fruits()
    assert len(fruits) == 2
    by_label = {f.label: f for f in fruits}
    assert set(by_label) == {"ripe", "unripe"}
    assert np.linalg.norm(by_label["ripe"].center_base_m - a) < 0.004
    assert np.linalg.norm(by_label["unripe"].center_base_m - b) < 0.004
    assert all(len(f.observations) == 4 for f in fruits)


def test_one_to_one_within_a_view():
    """Two detections in the same view are two fruit when they can be (touching), and one when
    their centres are closer than two real fruit can be (a mask split in two by a stem)."""
    rng = np.random.default_rng(3)
    c = np.array([0.55, 0.0, 0.82])
    T = views_around(c)["centre"]
    m = SemanticMap()
    m.add("centre", [observe(0, "centre", T, c, 0.03, rng), observe(1, "centre", T, c + [0, 0.061, 0], 0.03, rng)], T, CAM)
    assert len(m.fruits()) == 2
    m = SemanticMap()
    m.add("centre", [observe(0, "centre", T, c, 0.03, rng), observe(1, "centre", T, c + [0, 0.004, 0], 0.03, rng)], T, CAM)
    fruits = m.fruits()
    assert len(fruits) == 1 and len(fruits[0].observations) == 2


def test_map_json_and_picture(tmp_path):
    rng = np.random.default_rng(4)
    c = np.array([0.55, 0.0, 0.82])
    m = SemanticMap()
    for name, T in views_around(c).items():
        m.add(name, [observe(0, name, T, c, 0.03, rng)], T, CAM)
    no_depth = FruitObservation(id=5, view="extra", bbox_xyxy=np.zeros(4), score=0.5, area_px=10.0, centroid_px=np.zeros(2))
    m.add("extra", [no_depth])
    m.save(tmp_path / "map.json")
    data = json.loads((tmp_path / "map.json").read_text())
    assert data["n_observations"] == 5 and data["n_unplaced"] == 1
    assert len(data["fruits"]) == 1 and len(data["fruits"][0]["observations"]) == 4
    m.draw(tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 1000


def test_an_unsure_detection_seen_in_one_view_only_is_left_out_but_not_when_seen_twice():
    """Single-view detections under MapConfig.min_single_view_score were mostly phantoms on tuning
    plants; the same score from two views is a fruit."""
    from dataclasses import replace

    from p2ag.mapping.semantic_map import MapConfig

    rng = np.random.default_rng(3)
    c = np.array([0.55, 0.02, 0.82])
    views = views_around(c)
    cfg = MapConfig()
    for score, n_views, kept in ((cfg.min_single_view_score - 0.05, 1, False), (cfg.min_single_view_score + 0.05, 1, True),
                                 (cfg.min_single_view_score - 0.05, 2, True)):
        m = SemanticMap(cfg)
        for name in list(views)[:n_views]:
            m.add(name, [replace(observe(0, name, views[name], c, 0.03, rng), score=score)], T_base_cam=views[name], camera=CAM)
        assert (len(m.fruits()) == 1) is kept, (score, n_views)
        assert len(m.dropped) == (0 if kept else 1)


def test_a_partial_detection_placed_within_the_radius_sum_is_merged_but_touching_fruit_are_not():
    """A second track whose centre lies 0.84 radius sums from a fruit's (outside the association gate: a
    small partial mask of the same fruit, placed off by its few points) is the same fruit: two real
    fruit cannot overlap that much; two real fruit that touch (1.0 radius sums) stay two."""
    rng = np.random.default_rng(7)
    c = np.array([0.55, 0.0, 0.82])
    views = views_around(c)
    for gap, n_expected in ((0.84, 1), (1.0, 2)):
        m = SemanticMap()
        d = np.array([0.0, gap * (0.03 + 0.02), 0.0])
        for name in ("left", "centre", "right"):
            m.add(name, [observe(0, name, views[name], c, 0.03, rng)], T_base_cam=views[name], camera=CAM)
        m.add("top", [observe(1, "top", views["top"], c + d, 0.02, rng)], T_base_cam=views["top"], camera=CAM)
        fruits = m.fruits()
        assert len(fruits) == n_expected, gap
        if n_expected == 1:
            assert np.linalg.norm(fruits[0].center_base_m - c) < 0.02


def test_the_outline_radius_of_a_partial_mask_is_its_enclosing_circle_and_of_a_whole_one_half_its_width():
    from p2ag.mapping.semantic_map import MapConfig, outline_radius

    o = FruitObservation(id=0, view="v", bbox_xyxy=np.zeros(4), score=0.9, area_px=500.0, centroid_px=np.zeros(2),
                         width_m=0.012, edge_free_share=0.4, enclosing_radius_m=0.02)
    assert abs(outline_radius(o) - 0.93 * 0.02) < 1e-12  # a part: the enclosing circle (less the masks' overreach)
    o.edge_free_share = 0.9
    assert outline_radius(o) == 0.006  # the whole outline shows: half the width, as the paper
    o.edge_free_share, o.width_m = 0.4, 0.05
    assert outline_radius(o) == 0.025  # never less than half the width
    o.edge_free_share, o.enclosing_radius_m = None, None
    assert outline_radius(o, MapConfig()) == 0.025


def test_a_fruit_seen_once_in_part_keeps_its_outline_size_and_is_not_dropped_as_a_sliver():
    """One view of a 3 cm fruit whose mask is a sliver of its chord (half width 6 mm: the fit runs onto the
    smallest radius) but whose outline is mostly hidden and encloses a 3 cm circle: the map keeps it, with
    that size; the same view without the outline evidence is dropped as before."""
    rng = np.random.default_rng(3)
    c = np.array([0.55, 0.02, 0.82])
    T = views_around(c)["centre"]
    for free, kept in ((0.3, True), (None, False)):
        o = observe(0, "centre", T, c, 0.03, rng)
        o.width_m = 0.012
        o.points_base_m = o.points_base_m[:40]
        o.score = 0.95
        o.edge_free_share, o.enclosing_radius_m = free, (0.031 if free is not None else None)
        m = SemanticMap()
        m.add("centre", [o], T_base_cam=T, camera=CAM)
        fruits = m.fruits()
        if kept:
            assert len(fruits) == 1 and abs(fruits[0].outline_radius_m - 0.93 * 0.031) < 1e-9
            assert fruits[0].radius_m <= 0.0085 < 0.028 <= fruits[0].outline_radius_m  # the fit took the sliver
        else:
            assert fruits == [] and len(m.dropped) == 1 and m.dropped[0].radius_m <= 0.0085


def test_the_radius_prior_control_takes_a_cut_views_outline_instead_of_its_chord():
    """One near-planar view (too few points for a fit: the view's own radius is its prior) of a 2 cm fruit
    whose mask is cut to a 2 cm chord: ``width`` (shipped) keeps the chord's half, ``outline`` and
    ``fallback`` the enclosing circle's share; an unknown rule is refused."""
    import pytest

    from p2ag.mapping.semantic_map import MapConfig

    rng = np.random.default_rng(5)
    c = np.array([0.55, 0.02, 0.82])
    T = views_around(c)["centre"]
    radii = {}
    for rule in ("width", "fallback", "outline"):
        o = observe(0, "centre", T, c, 0.02, rng)
        o.width_m, o.points_base_m = 0.02, o.points_base_m[:5]
        o.edge_free_share, o.enclosing_radius_m = 0.4, 0.02
        m = SemanticMap(MapConfig(radius_prior=rule))
        m.add("centre", [o], T_base_cam=T, camera=CAM)
        radii[rule] = m.fruits()[0].radius_m
    assert abs(radii["width"] - 0.01) < 1e-9 and abs(radii["outline"] - 0.93 * 0.02) < 1e-9
    assert radii["fallback"] == radii["outline"]  # no fit here: the fallback is the outline's
    with pytest.raises(ValueError, match="radius_prior"):
        MapConfig(radius_prior="fit")


def observe_spheroid(oid, view, T_base_cam, center, a, c, rng, probs=RIPE, noise=0.0001, n=300):
    """The observation of a flattened fruit (radius across ``a``, height ``c``, axis z): its visible side's points."""
    obs = observe(oid, view, T_base_cam, center, a, rng, probs=probs, noise=0.0, n=n)
    P = center + (obs.points_base_m - center) * np.array([1.0, 1.0, c / a])
    obs.points_base_m = P + rng.normal(scale=noise, size=P.shape)
    return obs


def test_a_ripe_flattened_fruit_gets_its_radius_across_and_the_gate_checks_it():
    from p2ag.decision.pick import PickGate, derive_features
    from p2ag.mapping.semantic_map import MapConfig

    c = np.array([0.55, 0.02, 0.82])
    maps = {}
    for name, cfg, probs in (("grip", MapConfig(), RIPE), ("off", MapConfig(grip_fit=False, grip_views_floor=False), RIPE),
                              ("unripe", MapConfig(), UNRIPE)):
        rng = np.random.default_rng(7)
        m = SemanticMap(cfg)
        for view, T in views_around(c).items():
            m.add(view, [observe_spheroid(0, view, T, c, 0.0131, 0.0115, rng, probs=probs)], T_base_cam=T, camera=CAM)
        (maps[name],) = m.fruits()
    f = maps["grip"]
    assert abs(f.grip_radius_m - 0.0131) < 0.0003 and f.holding_radius_m == f.grip_radius_m
    assert f.radius_m < 0.0127  # the sphere meets the flattened fruit's curve over its top and bottom
    assert maps["off"].grip_radius_m is None and maps["off"].holding_radius_m == maps["off"].radius_m
    assert maps["unripe"].grip_radius_m is None  # only pick candidates are fitted
    gate = PickGate(min_views=1)
    assert gate.reason(f) is None and gate.reason(maps["off"]) == "not_graspable"
    row = {"radius_m": f.radius_m, "grip_radius_m": f.grip_radius_m, "clearance_m": 0.02, "reach_margin_m": 0.05}
    assert abs(derive_features(row)["margin_m"] - (f.grip_radius_m - 0.0125)) < 1e-12


def test_map_json_carries_the_grip_radius(tmp_path):
    rng = np.random.default_rng(8)
    c = np.array([0.55, 0.0, 0.82])
    m = SemanticMap()
    for name, T in views_around(c).items():
        m.add(name, [observe_spheroid(0, name, T, c, 0.02, 0.017, rng)], T, CAM)
    m.save(tmp_path / "map.json")
    (fruit,) = json.loads((tmp_path / "map.json").read_text())["fruits"]
    assert abs(fruit["grip_radius_m"] - 0.02) < 0.0005 and fruit["radius_m"] < fruit["grip_radius_m"]


def test_the_views_floor_keeps_a_ripe_fruits_radius_across_at_its_views_median_where_the_fit_is_refused():
    """``MapConfig.grip_views_floor`` (on since 2026-12-25): without the spheroid fit, a ripe fruit whose fused sphere
    comes out under its views' own radii is held by their median; off, or for an unripe fruit, nothing changes."""
    from p2ag.mapping.semantic_map import MapConfig

    c = np.array([0.55, 0.02, 0.82])
    maps = {}
    assert MapConfig().grip_views_floor
    for name, cfg, probs in (("off", MapConfig(grip_fit=False, grip_views_floor=False), RIPE), ("floor", MapConfig(grip_fit=False), RIPE),
                             ("unripe", MapConfig(grip_fit=False, grip_views_floor=True), UNRIPE)):
        rng = np.random.default_rng(7)
        m = SemanticMap(cfg)
        for view, T in views_around(c).items():
            m.add(view, [observe_spheroid(0, view, T, c, 0.0131, 0.0115, rng, probs=probs)], T_base_cam=T, camera=CAM)
        (maps[name],) = m.fruits()
    off, floor = maps["off"], maps["floor"]
    assert off.grip_radius_m is None and floor.radius_m == off.radius_m  # the sphere itself is left as it was
    assert floor.grip_radius_m is not None and floor.grip_radius_m > floor.radius_m
    assert floor.holding_radius_m == floor.grip_radius_m and floor.grip_radius_m < 0.0131 + 0.001
    assert maps["unripe"].grip_radius_m is None


def test_the_map_lays_its_views_colour_samples_onto_the_fruit_and_writes_the_surface_share(tmp_path):
    """Each view's pixel sample (projected from the true sphere: red below 0.8 of the visible surface from the
    blossom end, green shoulders above) goes onto the fused sphere; map.json carries the three keys."""
    from p2ag.geometry.camera import project
    from p2ag.mapping.surface_colour import CALYX_CAP_RAD
    from p2ag.types import PixelColourSample

    rng = np.random.default_rng(3)
    c = np.array([0.55, 0.02, 0.82])
    front = -1.0 + 0.8 * (1.0 + np.cos(CALYX_CAP_RAD))  # cos of the polar angle where the colour ends
    m = SemanticMap()
    for name, T in views_around(c).items():
        o = observe(0, name, T, c, 0.03, rng)
        d = rng.normal(size=(4000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        eye = T[:3, 3]
        d = d[(d @ ((eye - c) / np.linalg.norm(eye - c))) > 0.3]  # the side the camera sees, away from the rim
        P = c + 0.03 * d
        uv = project((P - T[:3, 3]) @ T[:3, :3], CAM).astype(np.float32)
        red = d[:, 2] < front
        hsv = np.where(red[:, None], [[5, 200, 150]], [[30, 190, 170]]).astype(np.uint8)
        o.colour_sample = PixelColourSample(uv=uv, hsv=hsv, red=red)
        m.add(name, [o], T_base_cam=T, camera=CAM)
    (f,) = m.fruits()
    assert f.surface_shoulders_seen and abs(f.surface_coloured_share - 0.8) < 0.05
    m.save(tmp_path / "map.json")
    (j,) = json.loads((tmp_path / "map.json").read_text())["fruits"]
    assert abs(j["surface_coloured_share"] - f.surface_coloured_share) < 1e-3
    assert j["surface_shoulders_seen"] is True and 0 < j["surface_observed_share"] <= 1
    # every band seen (the shoulders too): the lower bound is the share, in the map and in its JSON
    assert f.surface_lower_share is not None and f.surface_lower_share <= f.surface_coloured_share + 1e-9
    assert abs(j["surface_lower_share"] - f.surface_lower_share) < 1e-3
    assert j["dark_px_share"] is None  # no view measured its dark skin share
