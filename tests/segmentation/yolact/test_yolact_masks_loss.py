"""Mask assembly and cropping (numpy runtime and torch loss), and the hard-negative mining."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.segmentation.yolact.postprocess import assemble_masks


def test_assemble_masks_sigmoid_and_crop():
    # two prototypes on a 4x4 grid: left half and top half
    proto = np.zeros((4, 4, 2), np.float32)
    proto[:, :2, 0] = 1.0
    proto[:2, :, 1] = 1.0
    coef = np.array([[10.0, 0.0], [10.0, 10.0], [-10.0, 0.0]], np.float32)
    # logits: det 0: left half 10, else 0 (sigmoid 0.5, not > 0.5); det 1: 20/10/0; det 2: -10 left
    boxes = np.array([[0, 0, 4, 4], [0, 0, 4, 1], [0, 0, 4, 4]], np.float32)
    m = assemble_masks(proto, coef, boxes, 4, 4)  # same size: no resampling
    expected0 = np.zeros((4, 4), bool)
    expected0[:, :2] = True
    np.testing.assert_array_equal(m[0], expected0)
    expected1 = np.zeros((4, 4), bool)
    expected1[0, :] = True  # union of halves, but cropped to the first row
    np.testing.assert_array_equal(m[1], expected1)
    assert not m[2].any()


def test_assemble_masks_upsamples_and_crops_in_image_pixels():
    proto = np.ones((8, 8, 1), np.float32)
    coef = np.array([[5.0]], np.float32)
    boxes = np.array([[10.0, 20.0, 30.5, 41.0]], np.float32)
    m = assemble_masks(proto, coef, boxes, 64, 48)
    assert m.shape == (1, 64, 48)
    rows = np.flatnonzero(m[0].any(1))
    cols = np.flatnonzero(m[0].any(0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (20, 41, 10, 31)  # fractional x2 rounds outwards
    assert m[0, 20:41, 10:31].all()


def test_assemble_masks_empty():
    m = assemble_masks(np.zeros((8, 8, 4), np.float32), np.zeros((0, 4), np.float32), np.zeros((0, 4), np.float32), 5, 7)
    assert m.shape == (0, 5, 7)


def test_torch_crop_mask_matches_pixel_centres():
    torch = pytest.importorskip("torch")
    from p2ag.segmentation.yolact.loss import crop_mask

    masks = torch.ones(1, 10, 10)
    out = crop_mask(masks, torch.tensor([[0.2, 0.3, 0.5, 1.0]]))
    expected = torch.zeros(10, 10)
    expected[3:10, 2:5] = 1
    assert torch.equal(out[0], expected)


def test_hard_negative_mining_three_to_one():
    torch = pytest.importorskip("torch")
    from p2ag.segmentation.yolact.loss import hard_negative_conf_loss

    # one image, 10 anchors: 1 positive (class 1), 1 neutral, 8 negatives of known hardness
    conf_t = torch.tensor([[1, -1, 0, 0, 0, 0, 0, 0, 0, 0]])
    fg = torch.tensor([0.0, 9.0, 1.0, 5.0, 2.0, 4.0, 3.0, 0.5, 0.1, 0.2])  # foreground logit
    conf = torch.stack([torch.zeros(10), fg], -1)[None]
    loss, npos = hard_negative_conf_loss(conf, conf_t)
    assert int(npos) == 1
    ce = lambda logit, t: float(torch.nn.functional.cross_entropy(torch.tensor([[0.0, logit]]), torch.tensor([t])))
    # the positive plus the 3 hardest negatives (fg logits 5, 4, 3), never the neutral one (9)
    expected = ce(0.0, 1) + ce(5.0, 0) + ce(4.0, 0) + ce(3.0, 0)
    assert float(loss) == pytest.approx(expected, rel=1e-5)


def test_assemble_masks_equals_full_resize_then_crop():
    import cv2

    rng = np.random.default_rng(0)
    proto = rng.normal(0, 1, (24, 24, 4)).astype(np.float32)
    coef = rng.normal(0, 1, (6, 4)).astype(np.float32)
    h, w = 150, 200
    xy = rng.uniform(0, 150, (6, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(5, 80, (6, 2))], 1).astype(np.float32)
    boxes = np.minimum(boxes, [w, h, w, h]).astype(np.float32)
    got = assemble_masks(proto, coef, boxes, h, w)
    logits = (proto.reshape(-1, 4) @ coef.T).reshape(24, 24, 6)
    full = cv2.resize(logits, (w, h), interpolation=cv2.INTER_LINEAR) > 0
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        ref = np.zeros((h, w), bool)
        r0, r1, c0, c1 = int(np.floor(y1)), int(np.ceil(y2)), int(np.floor(x1)), int(np.ceil(x2))
        ref[r0:r1, c0:c1] = full[r0:r1, c0:c1, i]
        # equal up to pixels whose logit is within float error of the threshold
        assert (got[i] != ref).sum() <= 2
