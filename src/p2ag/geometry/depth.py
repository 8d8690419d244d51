"""Depth at a fruit: the centroid pixel, or the median of the eroded mask when that fails."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

EDGE_ABS_M = 0.01  # a 3x3 window spanning more than this (or EDGE_REL * depth) is a depth edge
EDGE_REL = 0.02


@dataclass(frozen=True)
class DepthSample:
    """Depth chosen for one fruit and where it came from."""

    depth_m: float | None
    source: str | None  # "centroid" | "mask_median" | None (no valid depth in the mask)
    valid_px: int  # valid depth pixels inside the mask


def valid_depth(depth_m: np.ndarray) -> np.ndarray:
    """Bool map of pixels with a reading (finite and > 0)."""
    return np.isfinite(depth_m) & (depth_m > 0)


def erode_mask(mask: np.ndarray) -> np.ndarray:
    """Erode a mask by about 15% of its equivalent radius (at least 1 px) to leave its edges out.

    Returns the mask itself when erosion would empty it.
    """
    area = int(mask.sum())
    if area == 0:
        return mask
    r = max(1, int(round(0.15 * math.sqrt(area / math.pi))))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    eroded = cv2.erode(mask.astype(np.uint8), kernel).astype(bool)
    return eroded if eroded.any() else mask


def is_depth_edge(depth_m: np.ndarray, u: int, v: int) -> bool:
    """True when the 3x3 window at (u, v) has a missing reading or spans a depth jump."""
    h, w = depth_m.shape
    win = depth_m[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
    ok = valid_depth(win)
    if not ok.all():
        return True
    d = float(depth_m[v, u])
    return float(win.max() - win.min()) > max(EDGE_ABS_M, EDGE_REL * d)


def sample_depth(depth_m: np.ndarray, mask: np.ndarray, centroid_uv: tuple[float, float], eroded: np.ndarray | None = None,
                 fx: float | None = None) -> DepthSample:
    """Depth at the segmentation centre, as in the paper, made sturdier.

    The centroid pixel (rounded) is used when it lies in the image and in the mask, has a
    reading, is not on a depth edge and (when ``fx`` is given) agrees with the rest of the fruit:
    a reading further than about one fruit radius from the eroded mask's median is an occluder
    (a stem across the fruit) or a hole, not the fruit. Otherwise the median of valid depth
    inside the eroded mask (``mask_median``); ``None`` when the mask holds no valid depth.
    """
    valid = valid_depth(depth_m)
    n_valid = int(np.count_nonzero(valid & mask))
    if n_valid == 0:
        return DepthSample(None, None, 0)
    region = erode_mask(mask) if eroded is None else eroded
    vals = depth_m[region & valid]
    if vals.size == 0:
        vals = depth_m[mask & valid]
    median = float(np.median(vals))
    cu, cv = centroid_uv
    if math.isfinite(cu) and math.isfinite(cv):
        u, v = int(round(cu)), int(round(cv))
        h, w = depth_m.shape
        if 0 <= u < w and 0 <= v < h and mask[v, u] and valid[v, u] and not is_depth_edge(depth_m, u, v):
            z = float(depth_m[v, u])
            if fx is None:
                return DepthSample(z, "centroid", n_valid)
            radius = median * math.sqrt(float(mask.sum()) / math.pi) / fx
            if abs(z - median) <= max(EDGE_ABS_M, 0.8 * radius):
                return DepthSample(z, "centroid", n_valid)
    return DepthSample(median, "mask_median", n_valid)
