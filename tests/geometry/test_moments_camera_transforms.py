import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from p2ag.geometry.camera import backproject, project
from p2ag.geometry.moments import mask_bbox, mask_moments
from p2ag.geometry.transforms import apply_transform, compose, invert_transform, look_at, make_transform, rot_x, rot_y, rot_z
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics(fx=600.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


def test_centroid_of_a_5x5_mask():
    # pixels (u, v): (1,1) (2,1) (3,1) (1,2): m00 = 4, m10 = 1+2+3+1 = 7, m01 = 1+1+1+2 = 5
    mask = np.zeros((5, 5), bool)
    mask[1, 1:4] = True
    mask[2, 1] = True
    area, u, v = mask_moments(mask)
    assert area == 4.0
    assert u == pytest.approx(7 / 4)
    assert v == pytest.approx(5 / 4)
    np.testing.assert_array_equal(mask_bbox(mask), [1, 1, 4, 3])


def test_empty_mask_moments():
    area, u, v = mask_moments(np.zeros((5, 5), bool))
    assert area == 0 and np.isnan(u) and np.isnan(v)


def test_equation_1_on_a_known_camera():
    # x = z (u - cx) / fx, y = z (v - cy) / fy
    p = backproject(620.0, 40.0, 2.0, CAM)
    np.testing.assert_allclose(p, [2.0 * 300 / 600, 2.0 * -200 / 500, 2.0])
    np.testing.assert_allclose(project(p, CAM), [620.0, 40.0])


@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.05, 20.0))
def test_backproject_then_project_returns_the_pixel(u, v, z):
    uv = project(backproject(u, v, z, CAM), CAM)
    np.testing.assert_allclose(uv, [u, v], atol=1e-6)


def test_transform_and_inverse():
    T = make_transform(rot_z(np.pi / 2), (1.0, 2.0, 3.0))
    p = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(apply_transform(T, p), [1.0, 3.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(apply_transform(invert_transform(T), [1.0, 3.0, 3.0]), p, atol=1e-12)
    np.testing.assert_allclose(compose(T, invert_transform(T)), np.eye(4), atol=1e-12)


angles = st.floats(-np.pi, np.pi)
vec = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5))


@settings(max_examples=60)
@given(angles, angles, angles, vec, angles, angles, vec, vec)
def test_transforms_compose(a, b, c, t1, d, e, t2, p):
    T_ab = make_transform(rot_z(a) @ rot_y(b) @ rot_x(c), t1)
    T_bc = make_transform(rot_x(d) @ rot_z(e), t2)
    direct = apply_transform(T_ab, apply_transform(T_bc, p))
    np.testing.assert_allclose(apply_transform(compose(T_ab, T_bc), p), direct, atol=1e-9)
    np.testing.assert_allclose(apply_transform(invert_transform(compose(T_ab, T_bc)), direct), p, atol=1e-9)


def test_look_at_points_the_optical_axis():
    T = look_at([0.0, -1.0, 0.5], [0.0, 0.0, 0.5])
    np.testing.assert_allclose(T[:3, 2], [0, 1, 0], atol=1e-12)  # z forward
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # y down in the image = world down
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)  # x right
    top = look_at([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])  # straight down: still a rotation
    np.testing.assert_allclose(top[:3, :3] @ top[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(top[:3, 2], [0, 0, -1], atol=1e-12)


def _angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


@settings(max_examples=60)
@given(angles, angles, angles, vec, angles, angles, vec, st.floats(0.0, 1.0))
def test_interpolate_pose_moves_on_the_line_and_the_shortest_arc(a, b, c, t1, d, e, t2, s):
    from p2ag.geometry.transforms import interpolate_pose

    A = make_transform(rot_z(a) @ rot_y(b) @ rot_x(c), t1)
    B = make_transform(rot_z(d) @ rot_x(e), t2)
    T = interpolate_pose(A, B, s)
    assert np.allclose(T[:3, 3], (1 - s) * np.asarray(t1) + s * np.asarray(t2), atol=1e-9)
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    whole = _angle(A[:3, :3].T @ B[:3, :3])
    assume(whole < 3.0)  # near a half turn the shortest arc is ill-defined and arccos loses precision
    assert abs(_angle(A[:3, :3].T @ T[:3, :3]) - s * whole) < 1e-6  # a constant rate along the arc
    assert np.allclose(interpolate_pose(A, B, 0.0), A, atol=1e-9) and np.allclose(interpolate_pose(A, B, 1.0), B, atol=1e-9)


def test_interpolate_pose_half_a_quarter_turn():
    from p2ag.geometry.transforms import interpolate_pose

    T = interpolate_pose(np.eye(4), make_transform(rot_z(np.pi / 2), [0.2, 0.0, 0.0]), 0.5)
    assert np.allclose(T[:3, :3], rot_z(np.pi / 4), atol=1e-12) and np.allclose(T[:3, 3], [0.1, 0.0, 0.0])
