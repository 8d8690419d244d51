"""Viewpoints (src/p2ag/mapping/viewpoints.py, owned by the simulator)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.mapping.viewpoints import QUARTER_SPHERE_NAMES, quarter_sphere_viewpoints, random_viewpoints
from p2ag.types import validate_rigid_transform

coord = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(cx=coord, cy=coord, cz=coord, radius=st.floats(0.1, 1.5), side=st.floats(0.05, 1.2), top=st.floats(0.05, 1.3),
       yaw=st.floats(-math.pi, math.pi))
def test_quarter_sphere_looks_at_centroid_from_radius(cx, cy, cz, radius, side, top, yaw):
    c = np.array([cx, cy, cz])
    towards = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    vps = quarter_sphere_viewpoints(c, radius=radius, side_angle=side, top_angle=top, towards_robot=towards)
    assert [v.name for v in vps] == list(QUARTER_SPHERE_NAMES)
    for v in vps:
        T = validate_rigid_transform(v.T_base_cam)
        to_c = c - T[:3, 3]
        assert np.isclose(np.linalg.norm(to_c), radius, atol=1e-9)
        assert np.allclose(T[:3, 2], to_c / radius, atol=1e-9)  # optical axis through the centroid
        assert T[:3, 1] @ np.array([0, 0, 1.0]) < 1e-9  # image down never points up
        assert abs(T[:3, 0] @ np.array([0, 0, 1.0])) < 1e-9  # no roll: image x horizontal
    by = {v.name: v.T_base_cam[:3, 3] for v in vps}
    # the robot faces the plant (along -towards); its left is (-towards) rotated +90 deg about z
    left_dir = np.cross(np.array([0, 0, 1.0]), -towards)
    assert (by["left"] - c) @ left_dir > 0 and (by["right"] - c) @ left_dir < 0
    assert np.isclose(by["centre"][2], cz)
    assert by["top"][2] > cz + radius * math.sin(top) - 1e-9
    assert np.isclose((by["left"] - c) @ np.cross(towards, [0, 0, 1.0]), -(by["right"] - c) @ np.cross(towards, [0, 0, 1.0]))


def test_left_is_robots_left_for_plant_ahead():
    vps = {v.name: v for v in quarter_sphere_viewpoints(np.array([0.9, 0.0, 0.1]), radius=0.4)}
    assert vps["left"].T_base_cam[1, 3] > 0.1 and vps["right"].T_base_cam[1, 3] < -0.1
    assert np.isclose(vps["centre"].T_base_cam[0, 3], 0.5)
    assert np.allclose(vps["centre"].T_base_cam[:3, 2], [1, 0, 0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 12))
def test_random_viewpoints_in_ranges_and_seeded(seed, n):
    c = np.array([0.9, 0.0, 0.1])
    a = random_viewpoints(c, n, np.random.default_rng(seed), radius_range=(0.3, 0.6), target_jitter_m=0.05)
    b = random_viewpoints(c, n, np.random.default_rng(seed), radius_range=(0.3, 0.6), target_jitter_m=0.05)
    assert len(a) == n
    for va, vb in zip(a, b):
        assert np.array_equal(va.T_base_cam, vb.T_base_cam)
        validate_rigid_transform(va.T_base_cam)
        d = np.linalg.norm(va.eye_base_m - c)
        assert 0.3 - 1e-9 <= d <= 0.6 + 1e-9
        to_t = va.target_base_m - va.eye_base_m
        assert np.allclose(va.T_base_cam[:3, 2], to_t / np.linalg.norm(to_t), atol=1e-9)
        assert va.eye_base_m[0] < c[0] + 1e-9  # on the robot's side of the plant
