"""How much of a fruit's outline a mask shows, and a radius that a partly hidden fruit does not shrink.

A leaf, a stem or a neighbour in front of a fruit cuts its mask, and so does the image border. The mask's
width on the centroid row is then a chord, not the diameter (the centroid of a C-shaped mask may lie on
the leaf that cuts it), so half the width measures such a fruit small. Two things are measured here:

- which of the mask's outer edge pixels are the fruit's own edge (:func:`hidden_edge`): an edge pixel is
  hidden when a depth reading just outside the mask lies nearer than the fruit's own just inside it
  (something in front), when it lies on the image border, or (without depth) when it touches another
  detection; :func:`free_edge_share` is the share of the outline that is not hidden;
- the smallest circle that encloses the mask (``cv2.minEnclosingCircle``): a mask lies within its
  fruit's silhouette, so this circle is never larger than the silhouette of a correctly segmented fruit,
  and a part that keeps two far apart points of the outline (a half, a C, two pieces either side of a
  stem) keeps the whole radius. :func:`radius_on_cone` turns it into metres: the fruit's centre lies on the
  ray through the circle's centre, at the distance ``d`` where a sphere of radius ``d sin(theta)`` (theta
  the circle's angular radius) passes through the mask's depth points (the median of the per-point
  solutions), so no depth at the hidden centre is needed.

A least-squares circle through the free edge pixels alone was tried first: on the segmenter's masks of
dense tuning plants (2221, 2224, 2235, 2244) it was well posed (arc over 100 degrees, residuals under
1.5 px, the mask inside it) for 7 of 37 masks, the masks' outlines being ragged by a pixel or two and
larger than the silhouette in places; the enclosing circle is measured for every mask.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from p2ag.types import CameraIntrinsics

#: an edge pixel is hidden when a reading within this window outside the mask is nearer than the mask's
#: farthest reading within it by more than ``OCCLUDER_MARGIN_M``
EDGE_WINDOW_PX = 5
OCCLUDER_MARGIN_M = 0.005
#: contour points are the centres of the mask's outer pixels; its edge runs half a pixel further out
EDGE_OFFSET_PX = 0.5


def edge_points(mask: np.ndarray) -> np.ndarray:
    """(N, 2) int (u, v) of the pixels on the outer contours of every component of ``mask``."""
    contours, _ = cv2.findContours(np.asarray(mask, np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), int)
    return np.unique(np.concatenate([c.reshape(-1, 2) for c in contours]), axis=0)


def hidden_edge(mask: np.ndarray, pts: np.ndarray, depth_m: np.ndarray | None = None,
                others: np.ndarray | None = None, window_px: int = EDGE_WINDOW_PX,
                margin_m: float = OCCLUDER_MARGIN_M) -> np.ndarray:
    """Bool (N,): which edge pixels ``pts`` (u, v) of ``mask`` (bool (H, W)) are hidden: on the array's
    border (a crop must keep a margin around the mask except at the image's border), next to a depth
    reading outside the mask nearer than the mask's own by ``margin_m``, or, without depth, next to
    another detection ``others`` (bool (H, W))."""
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    u, v = pts[:, 0], pts[:, 1]
    hidden = (u <= 0) | (v <= 0) | (u >= w - 1) | (v >= h - 1)
    kernel = np.ones((window_px, window_px), np.uint8)
    if depth_m is not None:
        d = np.asarray(depth_m, np.float32)
        valid = np.isfinite(d) & (d > 0)
        outside = np.where(valid & ~mask, d, np.float32(np.inf)).astype(np.float32)
        inside = np.where(valid & mask, d, np.float32(-np.inf)).astype(np.float32)
        nearest_out = cv2.erode(outside, kernel, borderType=cv2.BORDER_REPLICATE)[v, u]  # min filter
        farthest_in = cv2.dilate(inside, kernel, borderType=cv2.BORDER_REPLICATE)[v, u]  # max filter
        hidden |= np.isfinite(nearest_out) & np.isfinite(farthest_in) & (nearest_out < farthest_in - margin_m)
    elif others is not None:
        hidden |= cv2.dilate(np.asarray(others, np.uint8), kernel).astype(bool)[v, u]
    return hidden


def free_edge_share(mask: np.ndarray, depth_m: np.ndarray | None = None, others: np.ndarray | None = None) -> float:
    """The share of the mask's outline that is the fruit's own edge (0..1; 0 for an empty mask)."""
    pts = edge_points(mask)
    if len(pts) == 0:
        return 0.0
    return float(1.0 - hidden_edge(mask, pts, depth_m, others).mean())


def enclosing_circle(mask: np.ndarray) -> tuple[tuple[float, float], float] | None:
    """Centre (u, v) and radius (px, to the pixels' outer edges) of the smallest circle enclosing the mask."""
    pts = edge_points(mask)
    if len(pts) == 0:
        return None
    (cu, cv), r = cv2.minEnclosingCircle(pts.astype(np.float32).reshape(-1, 1, 2))
    return (float(cu), float(cv)), float(r) + EDGE_OFFSET_PX


def radius_on_cone(points_camera_m: np.ndarray, center_px: tuple[float, float], radius_px: float,
                   camera: CameraIntrinsics) -> float | None:
    """The radius (m) of the sphere whose silhouette is the circle (``center_px``, ``radius_px``) and whose
    near surface holds ``points_camera_m`` (M, 3), camera frame.

    The circle's centre pixel gives the ray ``a`` to the fruit's centre and its radius the half-angle
    ``theta`` of the cone that touches the fruit, so the centre is ``d a`` and the radius ``d sin(theta)``
    for some distance ``d``. Each surface point solves ``|p - d a| = d sin(theta)`` for one ``d`` on the
    near side (the larger root); the median over the points is taken. None without points.
    """
    P = np.asarray(points_camera_m, float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) == 0 or not radius_px > 0:
        return None
    u, v = center_px
    ray = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    a = ray / np.linalg.norm(ray)
    f = 0.5 * (camera.fx + camera.fy)
    # the circle's angular radius about its centre ray (the image plane lies f / a_z along that ray)
    s = math.sin(math.atan(radius_px * float(a[2]) / f))
    pa = P @ a
    disc = np.maximum(pa * pa - (1 - s * s) * (P * P).sum(1), 0.0)
    d = (pa + np.sqrt(disc)) / (1 - s * s)
    return float(np.median(d) * s)
