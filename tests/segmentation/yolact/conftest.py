"""Fixtures of the YOLACT tests."""

from __future__ import annotations

import json

import pytest


@pytest.fixture
def one_square_set(tmp_path) -> str:
    """``COCO_JSON:IMAGE_DIR`` of one black 32x32 photo with one 8x8 square fruit (a valid training set)."""
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((32, 32, 3), np.uint8))
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps({"images": [{"id": 1, "file_name": "a.png", "width": 32, "height": 32}],
                               "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [4, 4, 8, 8], "area": 64,
                                                "iscrowd": 0, "segmentation": [[4, 4, 12, 4, 12, 12, 4, 12]]}],
                               "categories": [{"id": 1, "name": "ripe"}]}))
    return f"{ann}:{tmp_path}"
