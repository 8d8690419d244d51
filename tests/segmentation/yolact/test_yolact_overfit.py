"""A tiny YOLACT overfits two synthetic images (coloured discs on a textured background)."""

from __future__ import annotations

import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")


def synthetic_image(seed: int, size: int = 128) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size]
    bg = np.stack([60 + 40 * np.sin(xx / 5.0 + seed), 110 + 30 * np.cos(yy / 7.0), 50 + 20 * np.sin((xx + yy) / 9.0)], -1)
    img = np.clip(bg + rng.normal(0, 12, bg.shape), 0, 255)
    masks = []
    centres = [(32, 36), (90, 40), (60, 95)] if seed == 0 else [(40, 80), (96, 96)]
    colours = [(220, 30, 30), (230, 120, 20), (120, 200, 40)]
    for k, (cx, cy) in enumerate(centres):
        r = 20 + 5 * k
        m = (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
        shade = 0.8 + 0.2 * np.cos((xx - cx) / r)[..., None]
        img = np.where(m[..., None], np.array(colours[k]) * shade, img)
        masks.append(m)
    return img.astype(np.uint8), np.stack(masks)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


@pytest.mark.slow
def test_tiny_model_overfits_two_images():
    from p2ag.segmentation.yolact.boxes import make_anchors
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.data import collate, make_targets
    from p2ag.segmentation.yolact.loss import yolact_loss
    from p2ag.segmentation.yolact.model import Yolact
    from p2ag.segmentation.yolact.postprocess import postprocess

    t0 = time.process_time()  # CPU time: wall time depends on who else shares the cores
    torch.manual_seed(0)
    torch.set_num_threads(1)
    cfg = YolactConfig(backbone="slim", size=128, fpn_channels=32, num_prototypes=8, proto_channels=32, head_channels=32)
    anchors = make_anchors(cfg)
    data = [synthetic_image(s) for s in (0, 1)]
    items = []
    for img, masks in data:
        t = make_targets(masks, np.zeros(len(masks), np.int64), cfg, anchors)
        t["image"] = np.ascontiguousarray(img.transpose(2, 0, 1)).astype(np.float32)
        items.append(t)
    batch = collate(items)
    model = Yolact(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    model.train()
    for it in range(500):
        for pg in opt.param_groups:
            pg["lr"] = 3e-3 * min(1.0, (it + 1) / 30) * (0.1 if it > 400 else 1.0)
        losses = yolact_loss(model(batch["image"]), batch)
        opt.zero_grad()
        losses["total"].backward()
        opt.step()
    # BatchNorm in eval mode after training on just two images: recompute its statistics
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.reset_running_stats()
                m.momentum = None
        for _ in range(3):
            model(batch["image"])
    model.eval()
    with torch.no_grad():
        outs = model(batch["image"])
    ious = []
    for b, (img, masks) in enumerate(data):
        loc, conf, coef, proto = (o[b].numpy() for o in outs)
        inst = postprocess(loc, conf, coef, proto, anchors, 128, 128, score_threshold=0.5)
        assert len(inst) == len(masks), f"image {b}: {len(inst)} detections for {len(masks)} discs"
        for m in masks:
            ious.append(max(mask_iou(m, p) for p in inst.masks))
    print("mask IoUs", np.round(ious, 3))
    assert min(ious) > 0.85 and np.mean(ious) > 0.9, f"mask IoUs {np.round(ious, 3)}"
    assert time.process_time() - t0 < 60, "took more than a minute of CPU"
