"""COCO mask and box AP: the code lives in :mod:`p2ag.metrics.coco` (below the stages, so that
training can score itself without importing evaluation); this name is kept for old imports."""

from p2ag.metrics.coco import METRIC_KEYS, coco_ap, has_masks

__all__ = ["METRIC_KEYS", "coco_ap", "has_masks"]
