"""COCO datasets for training: loading, augmentation and the per-anchor targets.

A dataset spec is ``COCO_JSON:IMAGE_DIR`` with an optional ``:train`` or ``:val`` suffix that
keeps only the photos :func:`p2ag.io.splits.laboro_split` puts in that split.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.io.coco import check_coco
from p2ag.io.frames import read_rgb  # noqa: F401 - the one image reader (re-exported for train/eval)
from p2ag.io.jsonfile import read_json
from p2ag.io.splits import laboro_split
from p2ag.segmentation.yolact import boxes as bx
from p2ag.segmentation.yolact.config import YolactConfig

RIPENESS = ("ripe", "half_ripe", "unripe", "rotten")


@dataclass
class DatasetSpec:
    annotations: Path
    images: Path
    split: str | None = None

    def __str__(self) -> str:
        return f"{self.annotations}:{self.images}" + (f":{self.split}" if self.split else "")


def parse_spec(spec: str) -> DatasetSpec:
    """Parse ``COCO_JSON:IMAGE_DIR[:train|:val]``."""
    parts = spec.split(":")
    split = None
    if len(parts) == 3 and parts[2] in ("train", "val"):
        split = parts.pop()
    if len(parts) != 2 or not parts[0] or not parts[1]:
        raise InputError(f"dataset must be COCO_JSON:IMAGE_DIR[:train|:val], got '{spec}'")
    ann, img = Path(parts[0]), Path(parts[1])
    if not ann.is_file():
        raise InputError("annotation file not found", ann)
    if not img.is_dir():
        raise InputError("image folder not found", img)
    return DatasetSpec(ann, img, split)


def category_to_class(name: str, class_names: list[str]) -> int | None:
    """The model's foreground class index for a dataset category, or None to ignore it. One class:
    every category is a tomato; otherwise the names map as everywhere in p2ag
    (:func:`p2ag.io.coco.map_category`, with tomato-ok-ng's ``NG`` -> rotten)."""
    if len(class_names) == 1:
        return 0
    from p2ag.io.coco import map_category

    try:
        label = map_category(name, ok_ng=True)
    except KeyError:
        return None
    return class_names.index(label) if label in class_names else None


def read_coco(path: Path) -> dict[str, Any]:
    """The raw COCO dict of ``path``, read strictly and checked (:func:`p2ag.io.coco.check_coco`)."""
    data = read_json(path, missing="annotation file not found")
    check_coco(data, path)
    return data


def ann_to_mask(ann: dict[str, Any], h: int, w: int) -> np.ndarray | None:
    from pycocotools import mask as mask_util

    seg = ann.get("segmentation")
    if not seg:
        return None
    if isinstance(seg, list):
        polys = [p for p in seg if len(p) >= 6]
        if not polys:
            return None
        rle = mask_util.merge(mask_util.frPyObjects(polys, h, w))
    elif isinstance(seg.get("counts"), list):
        rle = mask_util.frPyObjects(seg, h, w)
    else:
        rle = seg
    return mask_util.decode(rle).astype(bool)


def load_samples(spec: DatasetSpec, class_names: list[str], max_side: int = 640) -> list[dict[str, Any]]:
    """Images (downsized so the longest side is at most ``max_side``) with their masks and classes."""
    data = read_coco(spec.annotations)
    cats = {c["id"]: c.get("name", str(c["id"])) for c in data.get("categories", [])}
    by_image: dict[Any, list] = {}
    for a in data["annotations"]:
        by_image.setdefault(a.get("image_id"), []).append(a)
    out = []
    for im in data["images"]:
        name = im["file_name"]
        if spec.split and laboro_split(name) != spec.split:
            continue
        rgb = read_rgb(spec.images / name)
        h, w = rgb.shape[:2]
        masks, labels = [], []
        for a in by_image.get(im["id"], []):
            if a.get("iscrowd", 0):
                continue
            c = category_to_class(cats.get(a.get("category_id"), ""), class_names)
            if c is None:
                continue
            m = ann_to_mask(a, h, w)
            if m is None or not m.any():
                continue
            masks.append(m)
            labels.append(c)
        scale = min(1.0, max_side / max(h, w))
        if scale < 1.0:
            nw, nh = round(w * scale), round(h * scale)
            rgb = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
            masks = [cv2.resize(m.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_LINEAR) > 0 for m in masks]
        mk = np.stack(masks) if masks else np.zeros((0,) + rgb.shape[:2], bool)
        out.append({"name": name, "image": rgb, "masks": mk, "labels": np.array(labels, np.int64)})
    return out


# ----------------------------------------------------------------------------- augmentation
def photometric(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    x = img.astype(np.float32)
    if rng.random() < 0.8:  # brightness / contrast
        x = (x - 128.0) * rng.uniform(0.7, 1.3) + 128.0 + rng.uniform(-25, 25)
    x = np.clip(x, 0, 255).astype(np.uint8)
    if rng.random() < 0.8:  # saturation / hue
        hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV).astype(np.float32)
        hsv[..., 1] *= rng.uniform(0.7, 1.3)
        hsv[..., 0] = (hsv[..., 0] + rng.uniform(-5, 5)) % 180.0  # small: hue is what ripeness is
        hsv[..., 1:] = np.clip(hsv[..., 1:], 0, 255)
        x = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)
    return x


def augment(sample: dict[str, Any], size: int, rng: np.random.Generator, train: bool = True,
            min_pixels: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (image size x size x 3, masks (G, size, size) bool, labels (G,)), stretched to a square."""
    img, masks, labels = sample["image"], sample["masks"], sample["labels"]
    h, w = img.shape[:2]
    x0, y0, x1, y1 = 0, 0, w, h
    if train:
        if rng.random() < 0.7:  # scale and crop
            fw = rng.uniform(0.45, 1.0)
            fh = float(np.clip(fw * rng.uniform(0.8, 1.25), 0.3, 1.0))
            cw, ch = max(16, int(w * fw)), max(16, int(h * fh))
            x0 = int(rng.integers(0, w - cw + 1))
            y0 = int(rng.integers(0, h - ch + 1))
            x1, y1 = x0 + cw, y0 + ch
        img = photometric(img, rng)
    crop = img[y0:y1, x0:x1]
    out_img = cv2.resize(crop, (size, size), interpolation=cv2.INTER_LINEAR)
    if masks.shape[0]:
        mc = masks[:, y0:y1, x0:x1].astype(np.uint8)
        # cv2.resize handles up to 512 channels: (h, w, G)
        g = mc.shape[0]
        out_m = np.zeros((g, size, size), bool)
        for s in range(0, g, 256):
            chunk = np.ascontiguousarray(mc[s:s + 256].transpose(1, 2, 0))
            r = cv2.resize(chunk, (size, size), interpolation=cv2.INTER_LINEAR)
            if r.ndim == 2:
                r = r[..., None]
            out_m[s:s + 256] = r.transpose(2, 0, 1) > 0
        keep = out_m.reshape(g, -1).sum(1) >= min_pixels
        out_m, labs = out_m[keep], labels[keep]
    else:
        out_m, labs = np.zeros((0, size, size), bool), labels[:0]
    if train and rng.random() < 0.5:
        out_img = out_img[:, ::-1].copy()
        out_m = out_m[:, :, ::-1].copy()
    return out_img, out_m, labs


def masks_to_boxes(masks: np.ndarray) -> np.ndarray:
    """(G, 4) float32 point-form boxes (pixels, x2/y2 exclusive) of non-empty masks."""
    out = np.zeros((masks.shape[0], 4), np.float32)
    for i, m in enumerate(masks):
        rows = np.flatnonzero(m.any(1))
        cols = np.flatnonzero(m.any(0))
        out[i] = (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
    return out


def make_targets(masks: np.ndarray, labels: np.ndarray, cfg: YolactConfig, anchors: np.ndarray) -> dict[str, np.ndarray]:
    """Per-anchor targets for one augmented image (masks at the network's input size)."""
    s = cfg.size
    gt_boxes = masks_to_boxes(masks) / s
    idx, lab = bx.match(gt_boxes, anchors, cfg.pos_iou, cfg.neg_iou)
    conf_t = np.where(lab == 1, labels[idx] + 1 if len(labels) else 0, np.where(lab == 0, 0, -1)).astype(np.int64)
    loc_t = bx.encode(gt_boxes[idx], anchors).astype(np.float32) if len(labels) else np.zeros_like(anchors)
    hp = cfg.proto_size
    fs = cfg.feature_sizes[0]
    if masks.shape[0]:
        mf = masks.astype(np.float32).transpose(1, 2, 0)
        pm = cv2.resize(mf, (hp, hp), interpolation=cv2.INTER_AREA)
        pm = pm.reshape(hp, hp, -1).transpose(2, 0, 1)
        sm = cv2.resize(mf, (fs, fs), interpolation=cv2.INTER_AREA).reshape(fs, fs, -1).transpose(2, 0, 1)
    else:
        pm = np.zeros((0, hp, hp), np.float32)
        sm = np.zeros((0, fs, fs), np.float32)
    seg = np.zeros((cfg.num_classes, fs, fs), np.float32)
    for c in range(cfg.num_classes):
        if (labels == c).any():
            seg[c] = (sm[labels == c] > 0.5).max(0)
    return {"conf_t": conf_t, "loc_t": loc_t, "idx_t": idx, "proto_masks": (pm > 0.5).astype(np.float32),
            "gt_boxes": gt_boxes.astype(np.float32), "seg_t": seg}


class TrainDataset:
    """A torch-style map dataset (index -> tensors) over cached samples with augmentation."""

    def __init__(self, samples: list[dict[str, Any]], cfg: YolactConfig, seed: int, train: bool = True):
        self.samples, self.cfg, self.seed, self.train = samples, cfg, seed, train
        self.anchors = bx.make_anchors(cfg)
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict[str, Any]:
        rng = np.random.default_rng([self.seed, self.epoch, i])
        img, masks, labels = augment(self.samples[i], self.cfg.size, rng, self.train)
        t = make_targets(masks, labels, self.cfg, self.anchors)
        t["image"] = np.ascontiguousarray(img.transpose(2, 0, 1)).astype(np.float32)
        return t


def collate(batch: list[dict[str, Any]]) -> dict[str, Any]:
    import torch

    out: dict[str, Any] = {}
    for k in ("image", "conf_t", "loc_t", "idx_t", "seg_t"):
        out[k] = torch.from_numpy(np.stack([b[k] for b in batch]))
    out["proto_masks"] = [torch.from_numpy(b["proto_masks"]) for b in batch]
    out["gt_boxes"] = [torch.from_numpy(b["gt_boxes"]) for b in batch]
    return out
