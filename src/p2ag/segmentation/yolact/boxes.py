"""Anchors, box encoding/decoding, IoU, matching and Fast NMS.

Boxes inside the network are relative to the (square) network input: anchors and decoded
boxes are in [0, 1] units. "center form" is (cx, cy, w, h), "point form" is (x1, y1, x2, y2).
The numpy functions are the inference path; the ``*_t`` torch functions serve training and
are imported lazily (torch is not needed to run a model).
"""

from __future__ import annotations

import numpy as np

from p2ag.segmentation.yolact.config import YolactConfig

VARIANCES = (0.1, 0.2)


def make_anchors(cfg: YolactConfig) -> np.ndarray:
    """(A, 4) float32 center-form anchors, level by level (P3..P7), row-major, then aspect ratio.

    One scale per level; aspect ratio ``a`` gives w = s * sqrt(a), h = s / sqrt(a) (pixels of the
    input), divided by the input size.
    """
    out = []
    for fs, scale in zip(cfg.feature_sizes, cfg.scales):
        ys, xs = np.meshgrid(np.arange(fs), np.arange(fs), indexing="ij")
        cx = (xs.reshape(-1) + 0.5) / fs
        cy = (ys.reshape(-1) + 0.5) / fs
        per_ar = []
        for ar in cfg.aspect_ratios:
            w = scale * np.sqrt(ar) / cfg.size
            h = scale / np.sqrt(ar) / cfg.size
            per_ar.append(np.stack([cx, cy, np.full_like(cx, w), np.full_like(cx, h)], axis=1))
        out.append(np.stack(per_ar, axis=1).reshape(-1, 4))  # (fs*fs*n_ar, 4): location-major
    return np.concatenate(out, axis=0).astype(np.float32)


def center_to_point(b: np.ndarray) -> np.ndarray:
    return np.concatenate([b[..., :2] - b[..., 2:] / 2, b[..., :2] + b[..., 2:] / 2], axis=-1)


def point_to_center(b: np.ndarray) -> np.ndarray:
    return np.concatenate([(b[..., :2] + b[..., 2:]) / 2, b[..., 2:] - b[..., :2]], axis=-1)


def encode(matched_point: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """SSD box coding of point-form boxes against center-form anchors (with variances)."""
    c = point_to_center(matched_point)
    xy = (c[..., :2] - anchors[..., :2]) / (VARIANCES[0] * anchors[..., 2:])
    wh = np.log(np.maximum(c[..., 2:], 1e-9) / anchors[..., 2:]) / VARIANCES[1]
    return np.concatenate([xy, wh], axis=-1)


def decode(loc: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode`: (A, 4) offsets -> point-form boxes (relative units)."""
    xy = anchors[..., :2] + loc[..., :2] * VARIANCES[0] * anchors[..., 2:]
    wh = anchors[..., 2:] * np.exp(np.clip(loc[..., 2:] * VARIANCES[1], -10, 10))
    return np.concatenate([xy - wh / 2, xy + wh / 2], axis=-1)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU of point-form boxes."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(-1)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(-1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(-1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def match(gt_boxes: np.ndarray, anchors: np.ndarray, pos_iou: float = 0.5, neg_iou: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """Assign each anchor to a ground-truth box.

    Returns ``(gt_index, label)`` per anchor: ``gt_index`` is the best-overlapping gt box,
    ``label`` is 1 (positive: IoU >= pos_iou), 0 (negative: IoU < neg_iou) or -1 (neutral,
    ignored). Every gt box also claims its single best anchor as a positive (as in SSD/YOLACT),
    so no object goes unmatched.
    """
    a = anchors.shape[0]
    if gt_boxes.shape[0] == 0:
        return np.zeros(a, np.int64), np.zeros(a, np.int64)
    iou = box_iou(gt_boxes, center_to_point(anchors))  # (G, A)
    best_gt = iou.argmax(0)
    best_iou = iou.max(0)
    label = np.where(best_iou >= pos_iou, 1, np.where(best_iou < neg_iou, 0, -1)).astype(np.int64)
    # force each gt's best anchor (largest gts last, so small objects are not overwritten by big)
    order = np.argsort(-(gt_boxes[:, 2:] - gt_boxes[:, :2]).prod(-1))
    for g in order:
        j = int(iou[g].argmax())
        best_gt[j] = g
        label[j] = 1
    return best_gt.astype(np.int64), label


def fast_nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float = 0.5, top_k: int = 200) -> np.ndarray:
    """Fast NMS (YOLACT): indices into ``boxes`` that survive, highest score first.

    Sort by score, keep the ``top_k`` best, compute their IoU matrix, keep its upper triangle
    (each box against higher-scoring ones) and drop a box whose maximum IoU with any
    higher-scoring box exceeds the threshold, even if that box was itself dropped. This lets
    slightly more boxes be suppressed than greedy NMS, in one matrix operation.
    """
    if boxes.shape[0] == 0:
        return np.zeros(0, np.int64)
    order = np.argsort(-scores, kind="stable")[:top_k]
    iou = box_iou(boxes[order], boxes[order])
    iou = np.triu(iou, k=1)
    keep = iou.max(axis=0) <= iou_threshold
    return order[keep].astype(np.int64)


def greedy_nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float = 0.5) -> np.ndarray:
    """Classic greedy NMS (reference for tests)."""
    order = list(np.argsort(-scores, kind="stable"))
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        if order:
            ious = box_iou(boxes[[i]], boxes[order])[0]
            order = [o for o, v in zip(order, ious) if v <= iou_threshold]
    return np.array(keep, np.int64)
