"""From raw network outputs to :class:`p2ag.types.Instances`, in numpy (no torch).

Decode the boxes, drop low scores, Fast NMS per class, then assemble each kept detection's
mask as sigmoid(prototypes @ coefficients), upsample it to the image and crop it to its box.

Mask re-scoring (``mask_rescore`` > 0): a detection's score becomes its class probability times its
*maskness* to that power, the mean of sigmoid(prototypes @ coefficients) over the pixels of its box
(at the prototypes' resolution) where the mask is on (> 0.5), as SOLO scores its masks. A confident,
crisp mask keeps its score; a blurred one, whose pixels sit near 0.5, sinks in the ranking. Which
detections are kept is still decided on the class probability (``score_threshold``), so re-scoring
changes the scores and their order, not the set of masks at the runtime threshold.
"""

from __future__ import annotations

import cv2
import numpy as np

from p2ag.segmentation.yolact import boxes as bx
from p2ag.types import Instances


def proto_logits(proto: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """Mask logits (Hp, Wp, N) float32 at the prototypes' resolution: proto @ coef.T."""
    hp, wp = proto.shape[:2]
    return (proto.reshape(-1, proto.shape[-1]) @ coef.T).reshape(hp, wp, coef.shape[0]).astype(np.float32)


def maskness(logits: np.ndarray, boxes_rel: np.ndarray) -> np.ndarray:
    """(N,) mean sigmoid of each mask over the pixels of its box (``boxes_rel`` (N, 4) xyxy in 0..1) where
    it is above 0.5; 0 for a mask with no such pixel. ``logits`` (Hp, Wp, N) from :func:`proto_logits`."""
    hp, wp, n = logits.shape
    out = np.zeros(n, np.float64)
    for i in range(n):
        x1, y1, x2, y2 = np.asarray(boxes_rel[i], np.float64) * (wp, hp, wp, hp)
        c0, r0 = max(0, int(np.floor(x1))), max(0, int(np.floor(y1)))
        c1, r1 = min(wp, int(np.ceil(x2))), min(hp, int(np.ceil(y2)))
        z = logits[r0:r1, c0:c1, i]
        z = z[z > 0.0]  # sigmoid > 0.5
        if z.size:
            out[i] = float(np.mean(1.0 / (1.0 + np.exp(-z.astype(np.float64)))))
    return out


def assemble_masks(proto: np.ndarray, coef: np.ndarray, boxes_px: np.ndarray, height: int, width: int,
                   threshold: float = 0.5, logits: np.ndarray | None = None) -> np.ndarray:
    """Masks (N, height, width) bool: sigmoid(proto @ coef.T), resized to the image, cropped to boxes.

    ``proto`` (Hp, Wp, k), ``coef`` (N, k), ``boxes_px`` (N, 4) xyxy in image pixels (x2 exclusive).
    Only each box's pixels are interpolated (bilinear, with exactly the pixel mapping of a full
    ``cv2.resize`` to the image size), so the cost grows with the boxes' area, not the image's.
    ``logits`` (:func:`proto_logits` of these coefficients) saves computing them again.
    """
    n = coef.shape[0]
    out = np.zeros((n, height, width), bool)
    if n == 0:
        return out
    hp, wp = proto.shape[:2]
    if logits is None:
        logits = proto_logits(proto, coef)
    thr_logit = float(np.log(threshold / (1.0 - threshold)))  # sigmoid(x) > t  <=>  x > logit(t)
    sx, sy = wp / width, hp / height
    for i in range(n):
        x1, y1, x2, y2 = boxes_px[i]
        c0, r0 = max(0, int(np.floor(x1))), max(0, int(np.floor(y1)))
        c1, r1 = min(width, int(np.ceil(x2))), min(height, int(np.ceil(y2)))
        if c1 <= c0 or r1 <= r0:
            continue
        # destination pixel (u, v) of the crop samples the source at ((u + c0 + 0.5) * sx - 0.5, ...)
        M = np.array([[sx, 0.0, (c0 + 0.5) * sx - 0.5], [0.0, sy, (r0 + 0.5) * sy - 0.5]], np.float64)
        crop = cv2.warpAffine(np.ascontiguousarray(logits[..., i]), M, (c1 - c0, r1 - r0),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        out[i, r0:r1, c0:c1] = crop > thr_logit
    return out


def postprocess(loc: np.ndarray, conf: np.ndarray, coef: np.ndarray, proto: np.ndarray, anchors: np.ndarray,
                height: int, width: int, score_threshold: float = 0.3, nms_iou: float = 0.5, top_k: int = 200,
                max_detections: int = 100, mask_threshold: float = 0.5, mask_rescore: float = 0.0) -> Instances:
    """One image's raw outputs (no batch axis) -> Instances at (height, width).

    ``conf`` holds softmax probabilities with background first; the score of a detection is
    its class probability, times its :func:`maskness` to the power ``mask_rescore`` when that is
    above 0. Fast NMS runs per class, on the class probabilities.
    """
    boxes_rel = bx.decode(loc.astype(np.float32), anchors)
    fg = conf[:, 1:]
    all_idx, all_cls, all_scores = [], [], []
    for c in range(fg.shape[1]):
        sc = fg[:, c]
        cand = np.flatnonzero(sc > score_threshold)
        if cand.size == 0:
            continue
        keep = bx.fast_nms(boxes_rel[cand], sc[cand], nms_iou, top_k)
        all_idx.append(cand[keep])
        all_cls.append(np.full(keep.size, c, np.int64))
        all_scores.append(sc[cand[keep]])
    if not all_idx:
        return Instances.empty(height, width)
    idx = np.concatenate(all_idx)
    cls = np.concatenate(all_cls)
    scores = np.concatenate(all_scores)
    logits = None
    if mask_rescore > 0.0:
        logits = proto_logits(proto, coef[idx])
        scores = (scores * maskness(logits, np.clip(boxes_rel[idx], 0.0, 1.0)) ** mask_rescore).astype(np.float32)
    order = np.argsort(-scores, kind="stable")[:max_detections]
    idx, cls, scores = idx[order], cls[order], scores[order]
    if logits is not None:
        logits = np.ascontiguousarray(logits[..., order])
    scale = np.array([width, height, width, height], np.float32)
    boxes_px = np.clip(boxes_rel[idx] * scale, 0, scale).astype(np.float32)
    masks = assemble_masks(proto, coef[idx], boxes_px, height, width, mask_threshold, logits=logits)
    keep = (boxes_px[:, 2] > boxes_px[:, 0]) & (boxes_px[:, 3] > boxes_px[:, 1]) & masks.reshape(len(masks), -1).any(axis=1)
    return Instances(masks[keep], boxes_px[keep], scores[keep].astype(np.float32), cls[keep])


def preprocess(rgb: np.ndarray, size: int, purple_balance: bool = False) -> np.ndarray:
    """RGB uint8 (H, W, 3) -> float32 (1, 3, size, size) in 0..255 (stretched, as in training).
    ``purple_balance``: the resized image under purple LED light is first corrected towards the
    training photos' light (:func:`p2ag.colour.balance_purple_scene`; other light passes as it is)."""
    x = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_LINEAR)
    if purple_balance:
        from p2ag.colour import balance_purple_scene

        x = balance_purple_scene(x)
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None]).astype(np.float32)
