import time

import cv2
import numpy as np
import pytest

from p2ag.segmentation import make_segmenter
from p2ag.segmentation.base import Segmenter
from p2ag.segmentation.classical import ClassicalSegmenter
from p2ag.synthetic import Sphere, render_spheres
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics.from_fov(320, 240, np.deg2rad(58))


def iou(a, b):
    return (a & b).sum() / max(1, (a | b).sum())


def test_is_a_segmenter():
    seg = make_segmenter("classical")
    assert isinstance(seg, Segmenter) and seg.name == "classical"


def test_finds_separate_red_and_orange_fruit():
    spheres = [Sphere((-0.12, 0.0, 0.6), 0.035, "ripe"), Sphere((0.12, 0.02, 0.6), 0.035, "half_ripe")]
    frame, ids = render_spheres(spheres, CAM, seed=1)
    inst = ClassicalSegmenter().segment(frame.rgb)
    assert len(inst) == 2
    for i in range(2):
        best = max(iou(m, ids == i) for m in inst.masks)
        assert best > 0.85
    assert np.all((inst.scores > 0) & (inst.scores <= 1))


def test_watershed_splits_two_touching_fruit():
    # two red discs overlapping a little in the image: one colour blob, two fruit
    spheres = [Sphere((-0.03, 0.0, 0.6), 0.033, "ripe"), Sphere((0.031, 0.0, 0.62), 0.033, "ripe")]
    frame, ids = render_spheres(spheres, CAM, seed=2)
    inst = ClassicalSegmenter().segment(frame.rgb)
    assert len(inst) == 2
    for i in range(2):
        assert max(iou(m, ids == i) for m in inst.masks) > 0.75


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((48, 64, 3), np.uint8),
        np.full((48, 64, 3), 255, np.uint8),
        np.full((1, 1, 3), (200, 20, 20), np.uint8),
        np.full((30, 30, 3), (200, 20, 20), np.uint8),
        np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8),
    ],
)
def test_never_crashes(image):
    inst = ClassicalSegmenter().segment(image)
    assert inst.masks.shape[1:] == image.shape[:2]


def test_large_noisy_image_is_bounded_in_time_and_count():
    rng = np.random.default_rng(1)
    img = cv2.resize(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), (2000, 1500), interpolation=cv2.INTER_NEAREST)
    t = time.perf_counter()
    inst = ClassicalSegmenter().segment(img)
    assert time.perf_counter() - t < 20
    assert len(inst) <= 100


def test_real_photo_finds_large_red_and_orange_fruit(shared_data):
    import json

    from pycocotools import mask as mask_utils

    from p2ag.io.frames import read_rgb

    root = shared_data / "laboro-tomato" / "train"
    coco = json.loads((root / "annotations.json").read_text())
    cats = {c["id"]: c["name"] for c in coco["categories"]}
    img = coco["images"][0]
    rgb = read_rgb(root / "images" / img["file_name"])
    inst = ClassicalSegmenter().segment(rgb)
    ripe = [a for a in coco["annotations"] if a["image_id"] == img["id"] and "ripened" in cats[a["category_id"]] and a["area"] > 5000]
    assert ripe, "the first Laboro photo has large ripe/half-ripe fruit"
    found = 0
    for a in ripe:
        rle = mask_utils.frPyObjects(a["segmentation"], img["height"], img["width"])
        gt = mask_utils.decode(mask_utils.merge(rle)).astype(bool)
        if len(inst) and max(iou(m, gt) for m in inst.masks) > 0.5:
            found += 1
    assert found >= 0.5 * len(ripe)
