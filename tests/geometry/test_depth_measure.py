import numpy as np
import pytest

from p2ag.geometry.depth import sample_depth
from p2ag.geometry.measure import fruit_width, measure
from p2ag.geometry.transforms import make_transform, rot_z
from p2ag.types import CameraIntrinsics, Instances

CAM = CameraIntrinsics(fx=500.0, fy=500.0, cx=50.0, cy=40.0, width=101, height=81)


def disc_mask(cu=50, cv=40, r=10, shape=(81, 101)):
    v, u = np.mgrid[: shape[0], : shape[1]]
    return (u - cu) ** 2 + (v - cv) ** 2 <= r * r


def test_depth_at_the_centroid():
    mask = disc_mask()
    depth = np.full(mask.shape, 0.8, np.float32)
    s = sample_depth(depth, mask, (50.0, 40.0))
    assert s.source == "centroid" and s.depth_m == pytest.approx(0.8) and s.valid_px == mask.sum()


@pytest.mark.parametrize("hole", [0.0, np.nan])
def test_fallback_when_the_centroid_has_no_reading(hole):
    mask = disc_mask()
    depth = np.where(mask, 0.6, 1.5).astype(np.float32)
    depth[35:45, 45:55][mask[35:45, 45:55]] = np.linspace(0.55, 0.65, int(mask[35:45, 45:55].sum()))
    depth[40, 50] = hole
    s = sample_depth(depth, mask, (50.0, 40.0))
    assert s.source == "mask_median"
    assert s.valid_px == int(mask.sum()) - 1
    assert 0.55 <= s.depth_m <= 0.65


def test_fallback_when_the_centroid_is_outside_the_mask():
    ring = disc_mask(r=12) & ~disc_mask(r=6)
    depth = np.where(ring, 0.7, 0.0).astype(np.float32)
    s = sample_depth(depth, ring, (50.0, 40.0))
    assert s.source == "mask_median" and s.depth_m == pytest.approx(0.7)


def test_fallback_on_a_depth_edge():
    mask = disc_mask()
    depth = np.full(mask.shape, 0.5, np.float32)
    depth[:, 51:] = 0.9  # a jump right next to the centroid
    s = sample_depth(depth, mask, (50.0, 40.0))
    assert s.source == "mask_median"


def test_fallback_when_a_stem_crosses_the_centroid():
    # a 5 px wide stem 15 cm in front of the fruit, inside the (hole-filled) mask
    mask = disc_mask(r=12)
    depth = np.full(mask.shape, 0.6, np.float32)
    depth[:, 48:53] = 0.45
    assert sample_depth(depth, mask, (50.0, 40.0)).source == "centroid"  # without fx: the paper's rule
    s = sample_depth(depth, mask, (50.0, 40.0), fx=500.0)
    assert s.source == "mask_median" and s.depth_m == pytest.approx(0.6)


def test_no_depth_in_the_mask():
    s = sample_depth(np.zeros((81, 101), np.float32), disc_mask(), (50.0, 40.0))
    assert s.depth_m is None and s.source is None and s.valid_px == 0


def test_width_of_a_disc_of_known_radius_at_known_depth():
    # a flat disc of radius 10 px at z = 0.5 m: 21 px across the centroid row -> w = 0.5 * 21 / 500
    mask = disc_mask(r=10)
    depth = np.full(mask.shape, 0.5, np.float32)
    w, ends = fruit_width(depth, mask, (50.0, 40.0), 0.5, CAM)
    assert w == pytest.approx(0.5 * 21 / 500)
    np.testing.assert_allclose(ends[0], [0.5 * (39.5 - 50) / 500, 0.0, 0.5])
    np.testing.assert_allclose(ends[1], [0.5 * (60.5 - 50) / 500, 0.0, 0.5])


def test_measure_fills_every_field_and_the_base_frame():
    mask = disc_mask(cu=60, cv=30, r=8)
    depth = np.full(mask.shape, 1.0, np.float32)
    T = make_transform(rot_z(np.pi / 2), (0.1, 0.2, 0.3))
    inst = Instances.from_masks(mask[None], np.array([0.9]))
    (obs,) = measure(inst, depth, CAM, T, view="centre")
    assert obs.view == "centre" and obs.depth_source == "centroid" and obs.area_px == mask.sum()
    np.testing.assert_allclose(obs.centroid_px, [60, 30])
    np.testing.assert_allclose(obs.xyz_camera_m, [10 / 500, -10 / 500, 1.0])
    # rot_z(90): (x, y, z) -> (-y, x, z), then + t
    np.testing.assert_allclose(obs.xyz_base_m, [0.1 + 10 / 500, 0.2 + 10 / 500, 1.3])
    assert obs.width_m == pytest.approx(17 / 500)
    assert obs.points_base_m.shape[1] == 3 and len(obs.points_base_m) <= 400
    js = obs.to_json()
    assert set(js) == {"id", "bbox_xyxy", "score", "area_px", "centroid_px", "depth_m", "depth_source", "xyz_camera_m", "xyz_base_m", "width_m",
                       "edge_free_share", "enclosing_radius_m", "border_px"}
    # a disc on a flat wall at its own depth: nothing in front, so its whole outline is its own
    assert js["edge_free_share"] == 1.0 and obs.enclosing_radius_m == pytest.approx(8.5 / 500, rel=0.05)


def test_measure_without_depth_or_pose():
    inst = Instances.from_masks(disc_mask()[None])
    (obs,) = measure(inst, None, CAM)
    assert obs.depth_m is None and obs.xyz_camera_m is None and obs.width_m is None and obs.xyz_base_m is None
    (obs,) = measure(inst, np.full((81, 101), 0.5, np.float32), CAM)
    assert obs.xyz_camera_m is not None and obs.xyz_base_m is None


def test_measure_empty_and_empty_mask():
    assert measure(Instances.empty(81, 101), None, CAM) == []
    inst = Instances(np.zeros((1, 81, 101), bool), np.zeros((1, 4)), np.ones(1))
    (obs,) = measure(inst, np.full((81, 101), 0.5, np.float32), CAM)
    assert obs.area_px == 0 and obs.depth_m is None


def test_border_px_is_the_masks_distance_to_the_nearest_image_edge():
    """0 where the mask touches the edge (the image cuts the fruit off), else the pixels between them."""
    mask = np.zeros((20, 30), bool)
    mask[5:9, 3:7] = True  # box x 3..7, y 5..9: 3 px from the left edge
    (obs,) = measure(Instances.from_masks(mask[None]), None, CameraIntrinsics(100, 100, 15, 10, 30, 20))
    assert obs.border_px == 3 and obs.to_json()["border_px"] == 3
    mask[:, :] = False
    mask[12:20, 10:14] = True  # reaches the last row
    (obs,) = measure(Instances.from_masks(mask[None]), None, CameraIntrinsics(100, 100, 15, 10, 30, 20))
    assert obs.border_px == 0
    mask[:, :] = False
    mask[5:9, 24:29] = True  # 1 px from the right edge (x2 exclusive = 29 of 30)
    (obs,) = measure(Instances.from_masks(mask[None]), None, CameraIntrinsics(100, 100, 15, 10, 30, 20))
    assert obs.border_px == 1
