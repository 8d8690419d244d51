"""The YOLACT losses: smooth-L1 boxes, classification with online hard-negative mining (3:1),
mask BCE cropped to the ground-truth box and normalised by its area, and the semantic
segmentation auxiliary loss."""

from __future__ import annotations

import torch
import torch.nn.functional as F

BOX_ALPHA = 1.5
MASK_ALPHA = 6.125
SEG_ALPHA = 1.0
NEG_POS_RATIO = 3
MAX_MASKS = 100


def crop_mask(masks: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Zero ``masks`` (N, H, W) outside ``boxes`` (N, 4, relative point form)."""
    n, h, w = masks.shape
    xs = (torch.arange(w, dtype=masks.dtype, device=masks.device) + 0.5) / w
    ys = (torch.arange(h, dtype=masks.dtype, device=masks.device) + 0.5) / h
    inx = (xs[None, :] >= boxes[:, 0:1]) & (xs[None, :] < boxes[:, 2:3])  # (N, W)
    iny = (ys[None, :] >= boxes[:, 1:2]) & (ys[None, :] < boxes[:, 3:4])  # (N, H)
    return masks * (iny[:, :, None] & inx[:, None, :]).to(masks.dtype)


def hard_negative_conf_loss(conf: torch.Tensor, conf_t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Softmax cross-entropy on positives and the hardest 3x as many negatives per image.

    ``conf`` (B, A, C+1) logits, ``conf_t`` (B, A): 0 background, >0 class + 1, -1 ignored.
    Returns (summed loss, number of positives).
    """
    pos = conf_t > 0
    num_pos = pos.sum(1, keepdim=True)
    with torch.no_grad():
        bg_loss = torch.logsumexp(conf, -1) - conf[..., 0]  # loss if it were background
        bg_loss = bg_loss.masked_fill(conf_t != 0, -1.0)  # only true negatives are candidates
        _, order = bg_loss.sort(1, descending=True)
        _, rank = order.sort(1)
        num_neg = torch.clamp(NEG_POS_RATIO * num_pos.clamp(min=1), max=conf.shape[1] - 1)
        neg = (rank < num_neg) & (conf_t == 0)
    sel = pos | neg
    loss = F.cross_entropy(conf[sel], conf_t[sel], reduction="sum")
    return loss, pos.sum()


def yolact_loss(out: dict[str, torch.Tensor], batch: dict, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    conf_t, loc_t, idx_t = batch["conf_t"], batch["loc_t"], batch["idx_t"]
    pos = conf_t > 0
    conf_loss, num_pos = hard_negative_conf_loss(out["conf"], conf_t)
    npos = num_pos.clamp(min=1).float()
    box_loss = F.smooth_l1_loss(out["loc"][pos], loc_t[pos], reduction="sum")
    mask_losses = []
    proto = out["proto"]
    for b in range(proto.shape[0]):
        p_idx = torch.nonzero(pos[b]).squeeze(1)
        if p_idx.numel() == 0:
            continue
        if p_idx.numel() > MAX_MASKS:
            perm = torch.randperm(p_idx.numel(), generator=generator)[:MAX_MASKS]
            p_idx = p_idx[perm]
        gi = idx_t[b, p_idx]
        gt = batch["proto_masks"][b][gi]  # (P, Hp, Wp)
        boxes = batch["gt_boxes"][b][gi]  # (P, 4)
        logits = torch.einsum("hwk,pk->phw", proto[b], out["coef"][b, p_idx])
        bce = F.binary_cross_entropy_with_logits(logits, gt, reduction="none")
        bce = crop_mask(bce, boxes)
        hp, wp = gt.shape[-2:]
        area = ((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]) * hp * wp).clamp(min=1.0)
        mask_losses.append((bce.sum((1, 2)) / area).mean())
    mask_loss = torch.stack(mask_losses).mean() if mask_losses else proto.sum() * 0.0
    seg_loss = F.binary_cross_entropy_with_logits(out["seg"], batch["seg_t"], reduction="mean")
    losses = {
        "box": BOX_ALPHA * box_loss / npos,
        "conf": conf_loss / npos,
        "mask": MASK_ALPHA * mask_loss,
        "seg": SEG_ALPHA * seg_loss,
    }
    losses["total"] = sum(losses.values())
    return losses
