"""How much of a fused fruit's surface shows colour: its views' pixels laid onto its sphere.

A tomato's class is cut on the share of its surface that shows colour (Laboro: fully ripened at 90 %
or more, the USDA stages likewise), and a tomato colours from the blossom end (the bottom) upwards, the
shoulders round the calyx last. One view shows half of the fruit at most, seen from the side the shoulders
as a thin band at the top of the mask: a half-ripe fruit with green shoulders looks ripe from every side
view. So the share is measured on the surface, not on the image:

- every sampled pixel of every view (:class:`~p2ag.types.PixelColourSample`: its position and whether it
  is red to orange) is cast as a ray from that view's camera onto the fruit's fused sphere (the nearer
  intersection; a ray that misses it, at the mask's rim, meets it tangentially at its nearest point and is
  left out with the other grazing rays);
- the sphere's surface outside the calyx's cap (the top, ``CALYX_CAP_RAD`` from the vertical, as the
  simulator and Laboro leave it out) is cut into ``n_bands`` bands of equal area about the base frame's
  vertical (a hanging fruit's stem axis): equal steps of the cosine of the polar angle;
- in each band, the share of red surface is the pixels' red weighted by the surface each pixel covers
  (range squared over the cosine of its incidence; grazing rays, at the mask's rim, do not count);
- a band no view saw takes the share of the nearest band that some view saw (the top ones, the
  shoulders, that of the highest seen band);
- the fruit's share is the mean over the bands (they have equal areas), and the observed share the
  share of bands seen;
- its *lower bound*: the same mean with every band above the highest seen one taken green (the worst case: the
  shoulders colour last) and the unseen bands below it as above (colour spreads from the blossom end upwards, so
  a band under a seen one is at least as red as the nearest seen band above it). A fruit seen red up to the band
  under the shoulders has a lower bound of 0.9 whatever its shoulders show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from p2ag.classification.features import skin_pixels
from p2ag.geometry.camera import backproject
from p2ag.types import CameraIntrinsics, PixelColourSample

#: Polar angle (rad, from the top) of the cap the calyx covers: not counted (the simulator's and Laboro's rule).
CALYX_CAP_RAD = 0.35
#: Bands of equal area over the rest of the surface.
N_BANDS = 10
#: The top bands (round the calyx's cap) that stand for the shoulders.
SHOULDER_BANDS = 1
#: A band counts as seen with at least this many sampled pixels in it.
MIN_BAND_PX = 4
#: Pixels whose ray meets the sphere at an incidence cosine below this do not count: a grazing ray's pixel
#: covers much surface, poorly placed, and a mask's rim holds what lies behind the fruit.
MIN_INCIDENCE_COS = 0.25

_UP = np.array([0.0, 0.0, 1.0])


def surface_points(center: np.ndarray, radius: float, T_base_cam: np.ndarray, camera: CameraIntrinsics,
                   uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sphere's points where the pixels' rays meet it: ``(normals (M, 3), ranges (M,), incidence cosines
    (M,))`` in the base frame; a ray that misses the sphere takes its point nearest to the ray, a sphere
    around the camera or behind it gives rays of range <= 0 (the caller drops them)."""
    T = np.asarray(T_base_cam, float)
    uv = np.asarray(uv, float).reshape(-1, 2)
    d_cam = backproject(uv[:, 0], uv[:, 1], 1.0, camera)
    d = d_cam @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    oc = T[:3, 3] - np.asarray(center, float)
    b = d @ oc
    disc = b * b - (float(oc @ oc) - radius * radius)
    s = -b - np.sqrt(np.maximum(disc, 0.0))  # the near intersection, or the point of closest approach
    p = oc + s[:, None] * d
    n = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-12)
    return n, s, np.abs(np.sum(n * d, axis=1))


@dataclass(frozen=True)
class SurfaceColour:
    """What a fruit's views show of its surface: ``share`` of it coloured, ``observed_share`` of its bands seen,
    ``shoulders_seen``: whether one of the top ``SHOULDER_BANDS`` bands (round the calyx, the last part to
    colour) was seen, and ``lower_share``: the share's lower bound (the bands above the highest seen one taken green)."""

    share: float
    observed_share: float
    shoulders_seen: bool
    lower_share: float  # the share with every band above the highest seen one green (see the module)


def band_pixels(center: np.ndarray, radius: float, T_base_cam: np.ndarray, camera: CameraIntrinsics,
                sample: PixelColourSample | None, n_bands: int = N_BANDS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels of one view's ``sample`` that count on the fruit's sphere (see the module): ``(band (M,), surface
    weight (M,), red (M,) bool)``, band 0 at the blossom end; empty arrays when none does."""
    empty = (np.zeros(0, int), np.zeros(0), np.zeros(0, bool))
    if sample is None or len(sample.uv) == 0:
        return empty
    top = math.cos(CALYX_CAP_RAD)
    n, s, inc = surface_points(center, radius, T_base_cam, camera, sample.uv)
    cz = n @ _UP
    ok = (s > 0) & (cz < top) & (inc >= MIN_INCIDENCE_COS)
    skin = skin_pixels(np.asarray(sample.hsv))  # not the calyx's sepals, leaves at the rim, highlights
    if np.count_nonzero(skin) * 2 >= len(skin):  # unless they are most of the sample (a green fruit)
        ok &= skin
    if not ok.any():
        return empty
    band = np.clip(np.searchsorted(np.linspace(-1.0, top, n_bands + 1), cz[ok], side="right") - 1, 0, n_bands - 1)
    return band, s[ok] ** 2 / inc[ok], np.asarray(sample.red, bool)[ok]


def surface_coloured_share(center: np.ndarray, radius: float,
                           looks: Iterable[tuple[np.ndarray, CameraIntrinsics, PixelColourSample]],
                           n_bands: int = N_BANDS, min_band_px: int = MIN_BAND_PX) -> SurfaceColour | None:
    """The :class:`SurfaceColour` of a fruit of ``center`` (base frame) and ``radius`` from ``looks``
    (``(T_base_cam, camera, sample)`` per view; see the module); None when no pixel lands on the surface
    outside the calyx's cap."""
    red_w = np.zeros(n_bands)
    all_w = np.zeros(n_bands)
    count = np.zeros(n_bands, int)
    for T, cam, sample in looks:
        band, w, red = band_pixels(center, radius, T, cam, sample, n_bands)
        red_w += np.bincount(band, weights=w * red, minlength=n_bands)
        all_w += np.bincount(band, weights=w, minlength=n_bands)
        count += np.bincount(band, minlength=n_bands)
    seen = count >= min_band_px
    if not seen.any():
        return None
    idx = np.flatnonzero(seen)
    frac = np.where(seen, red_w / np.maximum(all_w, 1e-300), 0.0)
    # the lower bound: above the highest seen band green; up to it, each band as the nearest seen one at or above it
    lower = np.zeros(n_bands)
    lower[: idx[-1] + 1] = frac[idx[np.searchsorted(idx, np.arange(idx[-1] + 1))]]
    # an unseen band takes the nearest seen band's share (ties: the higher one, nearer the shoulders)
    for k in np.flatnonzero(~seen):
        dist = np.abs(idx - k) - 1e-3 * (idx > k)
        frac[k] = frac[idx[int(np.argmin(dist))]]
    return SurfaceColour(float(frac.mean()), float(seen.mean()), bool(seen[-SHOULDER_BANDS:].any()), float(lower.mean()))
