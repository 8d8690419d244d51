"""The coloured surface share of a fruit from its views' pixels (p2ag.mapping.surface_colour): a sphere
painted red below a known height and seen by known cameras, so the answer is exact up to the bands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from p2ag.mapping.surface_colour import CALYX_CAP_RAD, N_BANDS, surface_coloured_share, surface_points
from p2ag.mapping.viewpoints import look_from
from p2ag.types import CameraIntrinsics, PixelColourSample

CAM = CameraIntrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0, width=640, height=480)
CENTER = np.array([0.5, 0.0, 0.4])
RADIUS = 0.03
RED_HSV = (5, 200, 150)
GREEN_HSV = (30, 190, 170)  # a ripening fruit's green shoulder
SEPAL_HSV = (50, 180, 95)  # the calyx's sepals


def _edges() -> np.ndarray:
    return np.linspace(-1.0, math.cos(CALYX_CAP_RAD), N_BANDS + 1)


def look(eye, colour_of) -> tuple[np.ndarray, CameraIntrinsics, PixelColourSample]:
    """Every pixel of the sphere's silhouette seen from ``eye``, coloured by ``colour_of(cos polar angle)``."""
    T = look_from(np.asarray(eye, float), CENTER)
    vv, uu = np.mgrid[0:CAM.height, 0:CAM.width]
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float32)
    n, s, _ = surface_points(CENTER, RADIUS, T, CAM, uv)
    # keep the pixels whose ray meets the sphere: their closest approach lies on it
    d_cam = np.stack([(uv[:, 0] - CAM.cx) / CAM.fx, (uv[:, 1] - CAM.cy) / CAM.fy, np.ones(len(uv))], axis=1)
    d = d_cam @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    oc = T[:3, 3] - CENTER
    b = d @ oc
    hit = b * b - (oc @ oc - RADIUS ** 2) > 0
    hsv = np.array([colour_of(z) for z in n[hit, 2]], np.uint8)
    red = (hsv[:, 0] < 22) | (hsv[:, 0] > 165)
    return T, CAM, PixelColourSample(uv=uv[hit], hsv=hsv, red=red)


def side_and_top_looks(colour_of):
    c = CENTER
    return [look(c + [-0.4, 0.0, 0.0], colour_of), look(c + [-0.3, 0.0, 0.3], colour_of),
            look(c + [-0.3, 0.0, -0.3], colour_of), look(c + [0.0, 0.4, 0.0], colour_of)]


def test_a_fruit_red_up_to_a_band_edge_measures_that_share():
    edges = _edges()
    front = edges[8]  # red over the lowest 8 of 10 bands: 0.8 of the surface outside the calyx's cap
    sc = surface_coloured_share(CENTER, RADIUS, side_and_top_looks(lambda z: RED_HSV if z < front else GREEN_HSV))
    share, seen = sc.share, sc.observed_share
    assert seen == 1.0 and sc.shoulders_seen
    assert share == pytest.approx(0.8, abs=0.01)


def test_all_red_is_one_and_all_green_is_zero():
    assert surface_coloured_share(CENTER, RADIUS, side_and_top_looks(lambda z: RED_HSV)).share == pytest.approx(1.0)
    assert surface_coloured_share(CENTER, RADIUS, side_and_top_looks(lambda z: GREEN_HSV)).share == pytest.approx(0.0)


def test_sepals_do_not_count_but_green_shoulders_do():
    edges = _edges()
    sepals = surface_coloured_share(CENTER, RADIUS, side_and_top_looks(lambda z: SEPAL_HSV if z >= edges[9] else RED_HSV))
    shoulders = surface_coloured_share(CENTER, RADIUS, side_and_top_looks(lambda z: GREEN_HSV if z >= edges[9] else RED_HSV))
    assert sepals.share == pytest.approx(1.0)  # the top band takes its colour from the skin it shows (none): the band below
    assert shoulders.share == pytest.approx(0.9, abs=0.01)


def test_a_band_no_view_saw_takes_the_nearest_seen_bands_share():
    edges = _edges()
    # seen from above only: the lowest bands are not seen and take the lowest seen band's share (red)
    top_only = [look(CENTER + [0.0, 0.0, 0.4], lambda z: RED_HSV if z < edges[9] else GREEN_HSV)]
    sc = surface_coloured_share(CENTER, RADIUS, top_only)
    share, seen = sc.share, sc.observed_share
    assert seen < 0.7 and sc.shoulders_seen
    assert share == pytest.approx(0.9, abs=0.02)


def test_no_pixel_on_the_surface_is_none():
    empty = PixelColourSample(uv=np.zeros((0, 2), np.float32), hsv=np.zeros((0, 3), np.uint8), red=np.zeros(0, bool))
    assert surface_coloured_share(CENTER, RADIUS, [(look_from(CENTER + [-0.4, 0, 0], CENTER), CAM, empty)]) is None


@settings(max_examples=25, deadline=None)
@given(az=st.floats(-math.pi, math.pi), el=st.floats(-1.2, 1.2), u=st.floats(100, 540), v=st.floats(80, 400))
def test_surface_points_lie_on_the_sphere(az, el, u, v):
    eye = CENTER + 0.4 * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    n, s, inc = surface_points(CENTER, RADIUS, look_from(eye, CENTER), CAM, np.array([[u, v]]))
    assert np.linalg.norm(n[0]) == pytest.approx(1.0)
    assert s[0] > 0
    assert 0.0 <= inc[0] <= 1.0 + 1e-9


def test_views_from_below_do_not_see_the_shoulders():
    edges = _edges()
    below = [look(CENTER + [-0.35, y, -0.2], lambda z: RED_HSV if z < edges[9] else GREEN_HSV) for y in (-0.2, 0.0, 0.2)]
    sc = surface_coloured_share(CENTER, RADIUS, below)
    assert not sc.shoulders_seen
    # the unseen green shoulders take the highest seen band's red: why the gate asks for them to be seen
    assert sc.share == pytest.approx(1.0)
    above = surface_coloured_share(CENTER, RADIUS, below + [look(CENTER + [-0.3, 0.0, 0.3], lambda z: RED_HSV if z < edges[9] else GREEN_HSV)])
    assert above.shoulders_seen and above.share == pytest.approx(0.9, abs=0.01)


def test_the_lower_bound_takes_the_bands_above_the_highest_seen_one_green():
    edges = _edges()
    red_to_9 = lambda z: RED_HSV if z < edges[9] else GREEN_HSV  # noqa: E731  (0.9 of the surface red)
    below = [look(CENTER + [-0.35, y, -0.2], red_to_9) for y in (-0.2, 0.0, 0.2)]
    sc = surface_coloured_share(CENTER, RADIUS, below)
    assert not sc.shoulders_seen and sc.share == pytest.approx(1.0)
    # seen red up to the band under the shoulders: at least 0.9 whatever the shoulders show
    assert sc.lower_share == pytest.approx(0.9, abs=0.01)
    # green from band 6 up, seen from below: the bound is the red bands seen, never more
    red_to_6 = lambda z: RED_HSV if z < edges[6] else GREEN_HSV  # noqa: E731
    low = surface_coloured_share(CENTER, RADIUS, [look(CENTER + [-0.35, y, -0.2], red_to_6) for y in (-0.2, 0.0, 0.2)])
    assert low.lower_share == pytest.approx(0.6, abs=0.02) and low.lower_share <= low.share
    # every band seen: the bound is the share
    full = surface_coloured_share(CENTER, RADIUS, side_and_top_looks(red_to_9))
    assert full.lower_share == pytest.approx(full.share)
    # seen from above only: the unseen bands under the lowest seen one are as red as it
    top_only = surface_coloured_share(CENTER, RADIUS, [look(CENTER + [0.0, 0.0, 0.4], red_to_9)])
    assert top_only.shoulders_seen and top_only.lower_share == pytest.approx(top_only.share)


@settings(max_examples=20, deadline=None)
@given(k=st.integers(0, N_BANDS), els=st.lists(st.floats(-1.2, 1.2), min_size=1, max_size=4),
       azs=st.lists(st.floats(-math.pi, math.pi), min_size=4, max_size=4))
def test_the_lower_bound_never_exceeds_the_true_share(k, els, azs):
    edges = _edges()
    front = edges[k]  # red below it: k of the 10 bands
    looks = [look(CENTER + 0.4 * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]),
                  lambda z: RED_HSV if z < front else GREEN_HSV) for e, a in zip(els, azs)]
    sc = surface_coloured_share(CENTER, RADIUS, looks)
    if sc is not None:
        assert sc.lower_share <= k / N_BANDS + 0.02
        assert sc.lower_share <= sc.share + 1e-9
