"""Area, centroid and bounding box of a mask from image moments (section 3.4 of the paper)."""

from __future__ import annotations

import cv2
import numpy as np


def mask_moments(mask: np.ndarray) -> tuple[float, float, float]:
    """``(m00, u, v)``: area in pixels and centroid (m10/m00, m01/m00) of a bool (H, W) mask.

    The centroid is in pixel coordinates with the origin at the centre of the top-left
    pixel. An empty mask gives ``(0.0, nan, nan)``.
    """
    m = cv2.moments(np.ascontiguousarray(mask, dtype=np.uint8), binaryImage=True)
    area = float(m["m00"])
    if area <= 0:
        return 0.0, float("nan"), float("nan")
    return area, float(m["m10"] / area), float(m["m01"] / area)


def mask_bbox(mask: np.ndarray) -> np.ndarray:
    """xyxy box of a mask, x2/y2 exclusive (last column/row + 1); zeros for an empty mask."""
    m = np.asarray(mask)
    # a contiguous bool mask is read as uint8 in place (no copy of a full-frame mask per fruit)
    m = m.view(np.uint8) if m.dtype == np.bool_ and m.flags.c_contiguous else np.ascontiguousarray(m, dtype=np.uint8)
    x, y, w, h = cv2.boundingRect(m)
    return np.array([x, y, x + w, y + h], dtype=np.float32)
