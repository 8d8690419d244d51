"""The free edge of a mask and the radius of a partly hidden fruit (p2ag.geometry.silhouette)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.geometry.camera import depth_to_points
from p2ag.geometry.measure import measure
from p2ag.geometry.silhouette import enclosing_circle, free_edge_share, hidden_edge, edge_points, radius_on_cone
from p2ag.types import CameraIntrinsics, Instances

CAM = CameraIntrinsics(433.0, 433.0, 319.5, 239.5, 640, 480)


def sphere_scene(center: np.ndarray, radius: float, background_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Mask and depth (pinhole, pixel centres) of a sphere in front of a wall at ``background_m``."""
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    rays = np.stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, np.ones(u.shape)], -1)
    rn = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    b = rn @ center
    disc = b * b - (center @ center - radius * radius)
    hit = disc >= 0
    t = b - np.sqrt(np.maximum(disc, 0.0))
    depth = np.where(hit, t * rn[..., 2], background_m).astype(np.float32)
    return hit, depth


def silhouette_px(center: np.ndarray, radius: float) -> tuple[float, float, float]:
    d = float(np.linalg.norm(center))
    r = CAM.fx * radius / math.sqrt(d * d - radius * radius) * (d / center[2])
    return CAM.fx * center[0] / center[2] + CAM.cx, CAM.fy * center[1] / center[2] + CAM.cy, r


def hide(mask: np.ndarray, depth: np.ndarray, region: np.ndarray, depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``region`` covered by an occluder at ``depth_m`` (in front of the fruit)."""
    d = depth.copy()
    d[region] = depth_m
    return mask & ~region, d


def test_a_whole_disc_against_the_background_is_all_free_edge():
    mask, depth = sphere_scene(np.array([0.0, 0.0, 0.35]), 0.02)
    assert free_edge_share(mask, depth) == 1.0


def test_the_edge_along_an_occluder_in_front_is_hidden_and_the_rest_free():
    c = np.array([0.0, 0.0, 0.35])
    mask, depth = sphere_scene(c, 0.02)
    u0, _, _ = silhouette_px(c, 0.02)
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    part, d = hide(mask, depth, u < u0, 0.30)  # the left half behind a board 5 cm in front
    pts = edge_points(part)
    hidden = hidden_edge(part, pts, d)
    assert np.all(hidden[pts[:, 0] <= int(u0) + 1])  # the cut
    assert not np.any(hidden[pts[:, 0] >= int(u0) + 4])  # the arc
    # an occluder *behind* the fruit hides nothing
    behind, d2 = hide(mask, depth, (u < u0) & ~mask, 0.60)
    assert free_edge_share(behind, d2) == 1.0


def test_the_image_border_cuts_the_edge():
    mask = np.zeros((40, 40), bool)
    mask[0:10, 5:15] = True
    pts = edge_points(mask)
    hidden = hidden_edge(mask, pts)
    assert np.all(hidden[pts[:, 1] == 0]) and not np.any(hidden[pts[:, 1] == 9])


def test_without_depth_the_edge_touching_another_detection_is_hidden():
    mask = np.zeros((40, 40), bool)
    mask[10:20, 10:20] = True
    other = np.zeros_like(mask)
    other[10:20, 20:30] = True
    pts = edge_points(mask)
    hidden = hidden_edge(mask, pts, others=other)
    assert np.all(hidden[pts[:, 0] == 19]) and not np.any(hidden[pts[:, 0] == 10])


def test_the_enclosing_circle_of_a_disc_half_hidden_by_a_rectangle_is_the_disc_within_a_pixel():
    c = np.array([0.01, -0.02, 0.35])
    mask, depth = sphere_scene(c, 0.015)
    u0, v0, r = silhouette_px(c, 0.015)
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    part, d = hide(mask, depth, v > v0, 0.30)  # the lower half behind a leaf
    (cu, cv), rr = enclosing_circle(part)
    assert abs(rr - r) <= 1.0
    # and a fruit's radius in metres from it and the visible half's depth points
    R = radius_on_cone(depth_to_points(d, CAM, part), (cu, cv), rr, CAM)
    assert abs(R - 0.015) < 0.0015


def test_radius_on_cone_is_exact_for_a_whole_sphere():
    c = np.array([0.03, 0.01, 0.4])
    mask, depth = sphere_scene(c, 0.02)
    u0, v0, r = silhouette_px(c, 0.02)
    R = radius_on_cone(depth_to_points(depth, CAM, mask), (u0, v0), r, CAM)
    assert abs(R - 0.02) < 2e-4
    assert radius_on_cone(np.zeros((0, 3)), (u0, v0), r, CAM) is None


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-0.05, 0.05), y=st.floats(-0.05, 0.05), z=st.floats(0.25, 0.6), radius=st.floats(0.0125, 0.04),
       cut=st.floats(-0.5, 0.5), angle=st.floats(0, 2 * math.pi))
def test_a_straight_cut_through_the_disc_keeps_the_enclosing_radius(x, y, z, radius, cut, angle):
    """A disc cut by a straight occluder edge anywhere from 0.5 r before to 0.5 r past its centre (the part
    keeps a diameter's ends or more) keeps its enclosing radius to a few pixels; the radius in metres is
    never more than the true one by more than that many pixels' worth. The bound is 3 px, for the rasterised
    rim and cut: a bound of 1.2 px failed on a cut at 4.5 rad through a 3 cm fruit at 25 cm (1.30 px), and
    random cases reach about 2.5 px."""
    c = np.array([x, y, z])
    mask, depth = sphere_scene(c, radius)
    u0, v0, r = silhouette_px(c, radius)
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    n = np.array([math.cos(angle), math.sin(angle)])
    hidden_side = (u - u0) * n[0] + (v - v0) * n[1] > cut * r  # cut >= 0: the centre stays in view
    part, d = hide(mask, depth, hidden_side, max(z - radius - 0.03, 0.05))
    circle = enclosing_circle(part)
    assert circle is not None
    (cu, cv), rr = circle
    if cut >= 0:  # at least half the disc: the diameter on the cut is kept
        assert abs(rr - r) <= 3.0
    else:  # a cap: the chord's half, smaller than r, never larger
        assert rr <= r + 3.0
    R = radius_on_cone(depth_to_points(d, CAM, part), (cu, cv), rr, CAM)
    assert R is not None and R <= radius * (1 + 3.0 / r) + 1e-4


def test_measure_records_the_free_edge_and_the_enclosing_radius():
    c = np.array([0.0, 0.0, 0.35])
    mask, depth = sphere_scene(c, 0.02)
    u0, v0, r = silhouette_px(c, 0.02)
    v, u = np.mgrid[0:CAM.height, 0:CAM.width]
    part, d = hide(mask, depth, v < v0 - 0.3 * r, 0.30)  # the top 35 % hidden
    inst = Instances(masks=part[None], boxes=np.zeros((1, 4), np.float32), scores=np.ones(1, np.float32))
    (obs,) = measure(inst, d, CAM)
    assert obs.edge_free_share is not None and obs.edge_free_share < 0.8
    assert abs(obs.enclosing_radius_m - 0.02) < 0.0015
    whole = Instances(masks=mask[None], boxes=np.zeros((1, 4), np.float32), scores=np.ones(1, np.float32))
    (full,) = measure(whole, depth, CAM)
    assert full.edge_free_share == 1.0
    assert abs(full.enclosing_radius_m - 0.02) < 0.0007
