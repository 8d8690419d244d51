"""The classical baseline: colour thresholds, morphology and a distance-transform watershed.

Fast and simple, no training. It finds red, orange and yellow-green fruit against foliage,
splits touching fruit at the necks of the distance transform, and scores each instance by
how round, solid and fruit-coloured it is. It misses many green fruit (they share the
foliage's hue); the neural segmenter is what must beat it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from p2ag.types import Instances


@dataclass
class ClassicalConfig:
    """Thresholds of the classical segmenter (OpenCV HSV: H in 0..179, S and V in 0..255)."""

    work_size: int = 640  # longest side the image is resized to before segmenting
    red_hue: tuple[int, int] = (10, 165)  # red is H <= red_hue[0] or H >= red_hue[1]
    orange_hue: int = 22  # orange is red_hue[0] < H <= orange_hue
    green_hue: int = 36  # yellow-green is orange_hue < H <= green_hue
    min_saturation: int = 90
    min_value: int = 50
    green_min_saturation: int = 70
    green_min_value: int = 100
    min_area_frac: float = 0.0008  # smallest instance, as a fraction of the image area
    max_instances: int = 100
    peak_rel: float = 0.7  # watershed markers: blob cores where the distance transform exceeds this fraction of its maximum
    min_score: float = 0.3


class ClassicalSegmenter:
    """Colour + watershed instance segmentation (see module docstring)."""

    name = "classical"

    def __init__(self, config: ClassicalConfig | None = None):
        self.config = config or ClassicalConfig()

    # -- stages ---------------------------------------------------------------
    def colour_masks(self, rgb: np.ndarray) -> list[np.ndarray]:
        """uint8 0/1 maps of fruit-coloured pixels, one per colour group (red-orange, yellow-green),
        after morphology and hole filling; groups are split separately so that a green stem
        never merges with a red fruit."""
        c = self.config
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        red = ((h <= c.red_hue[0]) | (h >= c.red_hue[1])) & (s >= c.min_saturation) & (v >= c.min_value)
        orange = (h > c.red_hue[0]) & (h <= c.orange_hue) & (s >= c.min_saturation) & (v >= c.min_value)
        green = (h > c.orange_hue) & (h <= c.green_hue) & (s >= c.green_min_saturation) & (v >= c.green_min_value)
        k3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
        k5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
        out = []
        for group in (red | orange, green):
            mask = cv2.morphologyEx(group.astype(np.uint8), cv2.MORPH_OPEN, k3)
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k5)
            # fill holes (specular highlights, calyx) by drawing the outer contours filled
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            filled = np.zeros_like(mask)
            cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
            out.append(filled)
        return out

    def split(self, mask: np.ndarray) -> np.ndarray:
        """int32 label image (0 = background) with touching fruit split apart.

        A distance-transform split: the markers are the cores of each blob where the distance
        transform exceeds ``peak_rel`` of the blob's maximum (two fruit joined by a neck give
        two cores), and every pixel of the blob joins its nearest core.
        """
        c = self.config
        h, w = mask.shape
        min_area = max(12, int(c.min_area_frac * h * w))
        n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            return np.zeros((h, w), np.int32)
        dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
        markers = np.zeros((h, w), np.int32)
        next_label = 2
        for i in range(1, n):
            x, y, bw, bh, area = stats[i]
            if area < min_area:
                continue
            sl = (slice(y, y + bh), slice(x, x + bw))
            inside = comp[sl] == i
            d = np.where(inside, dist[sl], 0.0).astype(np.float32)
            cores = (d >= c.peak_rel * float(d.max())).astype(np.uint8)
            ncores, core_lab = cv2.connectedComponents(cores)
            sub = markers[sl]
            if ncores <= 2:
                sub[inside] = next_label
                next_label += 1
                continue
            # each blob pixel goes to its nearest core: the cut falls on the neck between fruit
            _, (iy, ix) = ndimage.distance_transform_edt(core_lab == 0, return_indices=True)
            nearest = core_lab[iy, ix]
            sub[inside] = nearest[inside] + next_label - 1
            next_label += ncores - 1
        labels = markers
        labels[(labels < 2) | (mask == 0)] = 0
        return labels

    def score(self, inst: np.ndarray, hsv: np.ndarray) -> float:
        """Confidence from solidity, circularity and mean saturation of one instance (uint8 0/1)."""
        contours, _ = cv2.findContours(inst, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return 0.0
        cnt = max(contours, key=cv2.contourArea)
        area = cv2.contourArea(cnt)
        hull = cv2.contourArea(cv2.convexHull(cnt))
        perim = cv2.arcLength(cnt, True)
        if area <= 0 or hull <= 0 or perim <= 0:
            return 0.0
        solidity = area / hull
        circularity = min(1.0, 4 * np.pi * area / perim**2)
        if solidity < 0.7 or circularity < 0.35:  # stems, leaf edges, shapes no fruit has
            return 0.0
        sat = float(hsv[..., 1][inst.astype(bool)].mean()) / 255.0
        return float(np.clip(0.45 * solidity + 0.35 * circularity + 0.2 * sat, 0.0, 1.0))

    # -- interface --------------------------------------------------------------
    def segment(self, rgb: np.ndarray) -> Instances:
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}")
        H, W = rgb.shape[:2]
        scale = min(1.0, self.config.work_size / max(H, W))
        small = rgb if scale == 1.0 else cv2.resize(rgb, (max(1, round(W * scale)), max(1, round(H * scale))), interpolation=cv2.INTER_AREA)
        hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
        h, w = small.shape[:2]
        min_area = max(12, int(self.config.min_area_frac * h * w))
        found: list[tuple[float, np.ndarray]] = []
        for mask in self.colour_masks(small):
            labels = self.split(mask)
            for lab in np.unique(labels):
                if lab == 0:
                    continue
                inst = (labels == lab).astype(np.uint8)
                if int(inst.sum()) < min_area:
                    continue
                s = self.score(inst, hsv)
                if s >= self.config.min_score:
                    found.append((s, inst))
        found.sort(key=lambda t: -t[0])
        found = found[: self.config.max_instances]
        if not found:
            return Instances.empty(H, W)
        masks = np.zeros((len(found), H, W), bool)
        for i, (_, inst) in enumerate(found):
            if scale != 1.0:
                inst = cv2.resize(inst, (W, H), interpolation=cv2.INTER_NEAREST)
            masks[i] = inst.astype(bool)
        return Instances.from_masks(masks, np.array([s for s, _ in found], np.float32)).non_empty()
