"""Lens models and depth registration, against exact ray-cast truth (p2ag.synthetic)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.geometry.distortion import Lens, Undistorter, distort_image, distort_points
from p2ag.geometry.registration import DepthRegistration
from p2ag.geometry.transforms import invert_transform, make_transform, rot_z
from p2ag.synthetic import Sphere, render_spheres
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics.from_fov(320, 240, math.radians(58.0))
LENSES = {"plumb_bob": Lens("plumb_bob", (-0.3, 0.0, 0.0, 0.0, 0.0)),
          "rational_polynomial": Lens("rational_polynomial", (-0.3, 0.05, 0.001, -0.001, 0.0, 0.02, 0.0, 0.0)),
          "equidistant": Lens("equidistant", (-0.05, 0.01, 0.0, 0.0))}


def test_lens_from_camera_info_values():
    assert Lens.from_model("plumb_bob", [0, 0, 0, 0, 0]) is None
    assert Lens.from_model("anything", []) is None  # no coefficients: nothing to undistort
    assert Lens.from_model("plumb_bob", [-0.3, 0, 0, 0, 0]).coeffs[0] == -0.3
    assert Lens.from_model("inverse_brown_conrady", [0.1, 0, 0, 0, 0]).model == "plumb_bob"
    assert len(Lens.from_model("rational_polynomial", [0.1] * 8).coeffs) == 8
    with pytest.raises(InputError, match="distortion model 'my_lens' is not supported"):
        Lens.from_model("my_lens", [0.1, 0, 0, 0, 0], "bag [/camera_info]")
    with pytest.raises(InputError, match="non-finite"):
        Lens.from_model("plumb_bob", [math.nan, 0, 0, 0, 0])
    with pytest.raises(InputError, match="takes 4 coefficients"):
        Lens.from_model("equidistant", [0.1] * 5)


@pytest.mark.parametrize("name", sorted(LENSES))
def test_undistort_points_inverts_the_lens(name):
    lens = LENSES[name]
    uv = np.array([[10.0, 12.0], [160.0, 120.0], [300.0, 20.0], [80.5, 200.25]])
    back = Undistorter(CAM, lens).points(distort_points(uv, CAM, lens))
    np.testing.assert_allclose(back, uv, atol=1e-3)


def _truth_centroids(ids: np.ndarray, n: int) -> np.ndarray:
    out = []
    for i in range(1, n + 1):
        v, u = np.nonzero(ids == i)
        out.append((u.mean(), v.mean()))
    return np.array(out)


@pytest.mark.parametrize("name", sorted(LENSES))
def test_an_undistorted_view_gives_the_true_centroids(name):
    """The fruit masks of a distorted view, undistorted, have the centroids of the ideal view (< 0.5 px),
    where ignoring the lens is off by pixels."""
    spheres = [Sphere((-0.12, -0.08, 0.5), 0.035), Sphere((0.13, 0.07, 0.55), 0.04), Sphere((0.0, 0.0, 0.6), 0.03),
               Sphere((0.16, -0.11, 0.5), 0.03)]
    _, ids = render_spheres(spheres, CAM)
    lens = LENSES[name]
    labels = (ids + 1).astype(np.float32)  # 0 = background, as the remap's border
    distorted = distort_image(labels, CAM, lens, nearest=True)
    undone = Undistorter(CAM, lens).depth(distorted)  # the nearest-neighbour remap of depth images
    truth = _truth_centroids(labels, len(spheres))
    err = np.linalg.norm(_truth_centroids(undone, len(spheres)) - truth, axis=1)
    assert err.max() < 0.5, err
    if name != "equidistant":  # the small fisheye coefficients move the fruit less
        assert np.linalg.norm(_truth_centroids(distorted, len(spheres)) - truth, axis=1).max() > 3.0


# ----------------------------------------------------------------------------- registration
DEPTH_CAM = CameraIntrinsics.from_fov(256, 192, math.radians(70.0))
T_COLOUR_DEPTH = make_transform(rot_z(0.03), (0.05, -0.01, 0.004))


SCENE_SPHERES = [Sphere((-0.1, -0.05, 0.5), 0.035), Sphere((0.08, 0.06, 0.55), 0.04), Sphere((0.02, 0.0, 0.42), 0.03)]


def two_camera_scene():
    """The same fruit seen by the colour camera and by a depth camera beside it (its own intrinsics)."""
    spheres_c = SCENE_SPHERES
    T_depth_colour = invert_transform(T_COLOUR_DEPTH)
    spheres_d = [Sphere(tuple(T_depth_colour[:3, :3] @ np.asarray(s.center_camera_m) + T_depth_colour[:3, 3]), s.radius_m, s.label)
                 for s in spheres_c]
    colour, ids_c = render_spheres(spheres_c, CAM)
    depth_view, _ = render_spheres(spheres_d, DEPTH_CAM)
    return colour, ids_c, depth_view.depth_m


def test_registered_depth_matches_the_colour_cameras_own_depth_on_the_fruit():
    colour, ids_c, depth_d = two_camera_scene()
    reg = DepthRegistration(DEPTH_CAM, CAM, T_COLOUR_DEPTH).register(depth_d)
    assert reg.shape == (CAM.height, CAM.width)
    fruit = ids_c >= 0
    edge = np.zeros_like(fruit)  # one pixel from a fruit's outline: mixed footprints there
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, -1), (1, -1), (-1, 1)):
        edge |= np.roll(ids_c, (dy, dx), axis=(0, 1)) != ids_c
    inner = fruit & ~edge
    covered = reg[inner] > 0
    assert covered.mean() > 0.97  # upsampled (256x192 -> 320x240) with no gaps
    err = np.abs(reg[inner][covered] - colour.depth_m[inner][covered])
    assert np.median(err) < 0.001 and np.percentile(err, 95) < 0.004, (np.median(err), np.percentile(err, 95))


def test_lower_resolution_depth_leaves_no_gaps_and_the_nearer_wins():
    colour_cam = CameraIntrinsics.from_fov(160, 120, math.radians(50.0))
    low = CameraIntrinsics.from_fov(40, 30, math.radians(50.0))
    reg = DepthRegistration(low, colour_cam, np.eye(4)).register(np.full((30, 40), 0.8, np.float32))
    assert (reg > 0).all() and np.allclose(reg, 0.8)
    high = CameraIntrinsics.from_fov(320, 240, math.radians(50.0))  # four depth pixels per colour pixel
    d = np.where(np.indices((240, 320)).sum(axis=0) % 2 == 0, 1.0, 0.5).astype(np.float32)
    reg = DepthRegistration(high, colour_cam, np.eye(4)).register(d)
    assert np.allclose(reg[1:-1, 1:-1], 0.5)  # every colour pixel is covered by near and far ones: near wins
    d[:, :] = 0.0
    assert not DepthRegistration(high, colour_cam, np.eye(4)).register(d).any()  # no reading stays 0


def test_registration_with_a_distorted_depth_lens():
    lens = Lens("plumb_bob", (-0.2, 0.0, 0.0, 0.0, 0.0))
    colour, ids_c, depth_d = two_camera_scene()
    distorted = distort_image(depth_d, DEPTH_CAM, lens, nearest=True)
    reg = DepthRegistration(DEPTH_CAM, CAM, T_COLOUR_DEPTH, depth_lens=lens).register(distorted)
    inner = (ids_c >= 0) & (reg > 0)
    assert inner.sum() > 0.9 * (ids_c >= 0).sum()
    assert np.median(np.abs(reg[inner] - colour.depth_m[inner])) < 0.002
