"""Anchors, matching, box coding and Fast NMS on hand-made and random cases."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.segmentation.yolact import boxes as bx
from p2ag.segmentation.yolact.config import YolactConfig


def test_anchor_layout_hand_computed():
    cfg = YolactConfig(backbone="slim", size=128)
    assert cfg.feature_sizes == (16, 8, 4, 2, 1)
    a = bx.make_anchors(cfg)
    assert a.shape == (3 * (256 + 64 + 16 + 4 + 1), 4)
    s3 = 24.0 / 550.0  # paper's P3 scale, relative to the input
    # first location of P3, aspect ratios 1, 1/2, 2 in that order
    np.testing.assert_allclose(a[0], [0.5 / 16, 0.5 / 16, s3, s3], rtol=1e-6)
    np.testing.assert_allclose(a[1], [0.5 / 16, 0.5 / 16, s3 * np.sqrt(0.5), s3 / np.sqrt(0.5)], rtol=1e-6)
    np.testing.assert_allclose(a[2], [0.5 / 16, 0.5 / 16, s3 * np.sqrt(2.0), s3 / np.sqrt(2.0)], rtol=1e-6)
    # second location: next column of the same row
    np.testing.assert_allclose(a[3, :2], [1.5 / 16, 0.5 / 16], rtol=1e-6)
    # row-major: location 16 is the start of the second row
    np.testing.assert_allclose(a[3 * 16, :2], [0.5 / 16, 1.5 / 16], rtol=1e-6)
    # the single P7 location is the centre, scale 384/550
    np.testing.assert_allclose(a[-3], [0.5, 0.5, 384 / 550, 384 / 550], rtol=1e-6)


def test_feature_sizes_match_network_for_odd_sizes():
    torch = pytest.importorskip("torch")
    from p2ag.segmentation.yolact.model import Yolact

    for size in (160, 200):
        cfg = YolactConfig(backbone="slim", size=size)
        m = Yolact(cfg).eval()
        with torch.no_grad():
            loc, conf, coef, proto = m(torch.zeros(1, 3, size, size))
        assert loc.shape[1] == bx.make_anchors(cfg).shape[0]
        assert proto.shape[1] == cfg.proto_size


def test_match_hand_made():
    anchors = np.array([
        [0.25, 0.25, 0.2, 0.2],   # exactly gt 0
        [0.27, 0.25, 0.2, 0.2],   # shifted by 0.02: IoU 0.18/0.22 = 0.818 -> positive for gt 0
        [0.75, 0.75, 0.2, 0.2],   # far from everything -> negative
        [0.75, 0.25, 0.2, 0.2],   # IoU with gt 1 between 0.4 and 0.5 -> neutral
        [0.30, 0.70, 0.5, 0.5],   # the only anchor near gt 2, IoU 0.16 -> forced positive (best anchor)
        [0.826, 0.25, 0.2, 0.2],  # exactly gt 1 (so anchor 3 is not gt 1's forced best anchor)
    ], np.float32)
    gt = np.array([
        [0.15, 0.15, 0.35, 0.35],
        [0.726, 0.15, 0.926, 0.35],
        [0.25, 0.65, 0.45, 0.85],
    ], np.float32)
    iou = bx.box_iou(gt, bx.center_to_point(anchors))
    assert 0.4 <= iou[1, 3] < 0.5
    idx, lab = bx.match(gt, anchors)
    assert lab.tolist() == [1, 1, 0, -1, 1, 1]
    assert idx[0] == 0 and idx[1] == 0 and idx[4] == 2 and idx[5] == 1


def test_match_no_gt_is_all_negative():
    anchors = bx.make_anchors(YolactConfig(size=128))
    idx, lab = bx.match(np.zeros((0, 4), np.float32), anchors)
    assert (lab == 0).all() and idx.shape == (anchors.shape[0],)


def test_encode_decode_round_trip():
    rng = np.random.default_rng(0)
    anchors = bx.make_anchors(YolactConfig(size=128))[:500]
    xy = rng.uniform(0, 0.8, (500, 2))
    wh = rng.uniform(0.01, 0.5, (500, 2))
    boxes = np.concatenate([xy, xy + wh], 1).astype(np.float32)
    loc = bx.encode(boxes, anchors)
    np.testing.assert_allclose(bx.decode(loc, anchors), boxes, atol=1e-5)
    # zero offsets decode to the anchor itself
    np.testing.assert_allclose(bx.decode(np.zeros_like(anchors), anchors), bx.center_to_point(anchors), atol=1e-7)


def _brute_force_fast_nms(boxes, scores, thr):
    """The definition: keep a box iff no higher-scoring box overlaps it by more than thr."""
    keep = []
    for j in range(len(boxes)):
        ok = True
        for i in range(len(boxes)):
            higher = scores[i] > scores[j] or (scores[i] == scores[j] and i < j)
            if higher and bx.box_iou(boxes[[i]], boxes[[j]])[0, 0] > thr:
                ok = False
        if ok:
            keep.append(j)
    return sorted(keep, key=lambda k: -scores[k])


@pytest.mark.parametrize("seed", range(5))
def test_fast_nms_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 60
    xy = rng.uniform(0, 1, (n, 2))
    wh = rng.uniform(0.05, 0.3, (n, 2))
    boxes = np.concatenate([xy, xy + wh], 1).astype(np.float32)
    scores = rng.uniform(0, 1, n).astype(np.float32)
    fast = bx.fast_nms(boxes, scores, 0.5, top_k=1000)
    assert fast.tolist() == _brute_force_fast_nms(boxes, scores, 0.5)
    greedy = bx.greedy_nms(boxes, scores, 0.5)
    assert set(fast.tolist()) <= set(greedy.tolist())  # Fast NMS suppresses at least as much


def test_fast_nms_equals_greedy_on_separate_clusters():
    rng = np.random.default_rng(3)
    boxes, scores = [], []
    for c in range(6):  # clusters far apart: no suppression chains across clusters
        base = np.array([c * 2.0, 0, c * 2.0 + 1, 1])
        for _ in range(5):
            boxes.append(base + rng.uniform(-0.05, 0.05, 4))
            scores.append(rng.uniform())
    boxes, scores = np.array(boxes, np.float32), np.array(scores, np.float32)
    fast = bx.fast_nms(boxes, scores, 0.5)
    assert fast.tolist() == bx.greedy_nms(boxes, scores, 0.5).tolist()
    assert len(fast) == 6


def test_fast_nms_top_k_and_empty():
    assert bx.fast_nms(np.zeros((0, 4), np.float32), np.zeros(0, np.float32)).size == 0
    boxes = np.array([[i * 2, 0, i * 2 + 1, 1] for i in range(10)], np.float32)
    scores = np.arange(10, dtype=np.float32)
    assert bx.fast_nms(boxes, scores, 0.5, top_k=3).tolist() == [9, 8, 7]
