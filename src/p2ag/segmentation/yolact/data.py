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

from p2ag.choices import LABELS
from p2ag.errors import InputError
from p2ag.io.coco import check_coco
from p2ag.io.frames import read_rgb  # noqa: F401 - the one image reader (re-exported for train/eval)
from p2ag.io.jsonfile import read_json
from p2ag.io.splits import laboro_split
from p2ag.segmentation.yolact import boxes as bx
from p2ag.segmentation.yolact.config import YolactConfig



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
@dataclass(frozen=True)
class AugmentOptions:
    """Training augmentation (``p2ag train segmenter --colour-aug / --scale-aug / --copy-paste``).

    ``colour``: 'basic' (brightness/contrast, saturation 0.7-1.3, hue +-5 on the photo, as the
    shipped model's first three stages) or 'strong' (on the network-size image: 60% of the time a
    random light from :func:`p2ag.colour.random_illuminant` (white-balance shift or red+blue LED
    cast, exposure gain, gamma), then brightness/contrast, saturation 0.5-1.5 and hue +-``hue_deg``).
    ``scale``: 'basic' (70% of the time a crop of 45-100% of the side, aspect jitter) or 'strong'
    (80%: crops of 30-100% and, a quarter of those, zoom-out to a window up to 2x the photo, padded
    with its mean colour, so fruit appear smaller). ``copy_paste``: probability of pasting 1-6
    fruit (image pixels under their masks) cut from other training images of the same data set,
    rescaled 0.6-1.4x at random places; the fruit they cover lose those pixels.
    """

    colour: str = "strong"
    scale: str = "strong"
    copy_paste: float = 0.5
    hue_deg: float = 10.0  # OpenCV hue units (0..180) in 'strong'; keep small for ripeness classes
    led_share: float = 0.35

    def __post_init__(self) -> None:
        if self.colour not in ("basic", "strong"):
            raise InputError(f"colour augmentation must be 'basic' or 'strong', got '{self.colour}'")
        if self.scale not in ("basic", "strong"):
            raise InputError(f"scale augmentation must be 'basic' or 'strong', got '{self.scale}'")
        if not 0.0 <= self.copy_paste <= 1.0:
            raise InputError(f"copy-paste probability must be in [0, 1], got {self.copy_paste}")

    def to_dict(self) -> dict[str, Any]:
        return {"colour": self.colour, "scale": self.scale, "copy_paste": self.copy_paste, "hue_deg": self.hue_deg,
                "led_share": self.led_share}


#: The augmentation of the shipped model's first three training stages.
BASIC_AUGMENT = AugmentOptions(colour="basic", scale="basic", copy_paste=0.0)


def _jitter_hsv(x: np.ndarray, rng: np.random.Generator, sat: tuple[float, float], hue: float) -> np.ndarray:
    hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV).astype(np.float32)
    hsv[..., 1] *= rng.uniform(*sat)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-hue, hue)) % 180.0
    hsv[..., 1:] = np.clip(hsv[..., 1:], 0, 255)
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)


def photometric(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    x = img.astype(np.float32)
    if rng.random() < 0.8:  # brightness / contrast
        x = (x - 128.0) * rng.uniform(0.7, 1.3) + 128.0 + rng.uniform(-25, 25)
    x = np.clip(x, 0, 255).astype(np.uint8)
    if rng.random() < 0.8:  # saturation / hue
        x = _jitter_hsv(x, rng, (0.7, 1.3), 5.0)  # small: hue is what ripeness is
    return x


def photometric_strong(img: np.ndarray, rng: np.random.Generator, hue_deg: float = 10.0,
                       led_share: float = 0.35) -> np.ndarray:
    """Other lights and cameras: a random illuminant (white balance, LED cast, gain, gamma), then
    brightness/contrast, saturation and hue jitter."""
    from p2ag.colour import apply_illuminant, random_illuminant

    x = img
    if rng.random() < 0.6:
        x = apply_illuminant(x, random_illuminant(rng, led_share))
    if rng.random() < 0.5:
        x = np.clip((x.astype(np.float32) - 128.0) * rng.uniform(0.75, 1.25) + 128.0 + rng.uniform(-20, 20),
                    0, 255).astype(np.uint8)
    if rng.random() < 0.8:
        x = _jitter_hsv(x, rng, (0.5, 1.5), hue_deg)
    return x


def _paste_fruit(img: np.ndarray, masks: np.ndarray, labels: np.ndarray, donors: list[dict[str, Any]],
                 rng: np.random.Generator, min_pixels: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copy-paste: fruit of ``donors`` pasted into ``img`` (masks of covered fruit lose those pixels)."""
    h, w = img.shape[:2]
    img = img.copy()
    masks = list(masks)
    labels = list(labels)
    budget = int(rng.integers(1, 7))
    for d in donors:
        n = d["masks"].shape[0]
        if n == 0 or budget <= 0:
            continue
        for j in rng.permutation(n)[:min(budget, 3)]:
            m = d["masks"][j]
            rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
            y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
            s = rng.uniform(0.6, 1.4) * min(1.0, 0.5 * h / (y1 - y0), 0.5 * w / (x1 - x0))
            pw, ph = max(2, round((x1 - x0) * s)), max(2, round((y1 - y0) * s))
            patch = cv2.resize(d["image"][y0:y1, x0:x1], (pw, ph), interpolation=cv2.INTER_LINEAR)
            pm = cv2.resize(m[y0:y1, x0:x1].astype(np.uint8), (pw, ph), interpolation=cv2.INTER_LINEAR) > 0
            if rng.random() < 0.5:
                patch, pm = patch[:, ::-1], pm[:, ::-1]
            if pm.sum() < min_pixels or ph > h or pw > w:
                continue
            py, px = int(rng.integers(0, h - ph + 1)), int(rng.integers(0, w - pw + 1))
            full = np.zeros((h, w), bool)
            full[py:py + ph, px:px + pw] = pm
            region = img[py:py + ph, px:px + pw]
            region[pm] = patch[pm]
            masks = [mm & ~full for mm in masks]
            masks.append(full)
            labels.append(d["labels"][j])
            budget -= 1
    keep = [i for i, mm in enumerate(masks) if mm.sum() >= min_pixels]
    mk = np.stack([masks[i] for i in keep]) if keep else np.zeros((0, h, w), bool)
    return img, mk, np.array([labels[i] for i in keep], np.int64)


def _resize_masks(masks: np.ndarray, width: int, height: int) -> np.ndarray:
    """(G, h, w) bool -> (G, height, width) bool by bilinear resize of 0/1 (cv2 takes 512 channels at most)."""
    g = masks.shape[0]
    out = np.zeros((g, height, width), bool)
    mc = masks.astype(np.uint8)
    for s in range(0, g, 256):
        chunk = np.ascontiguousarray(mc[s:s + 256].transpose(1, 2, 0))
        r = cv2.resize(chunk, (width, height), interpolation=cv2.INTER_LINEAR)
        if r.ndim == 2:
            r = r[..., None]
        out[s:s + 256] = r.transpose(2, 0, 1) > 0
    return out


def _window(w: int, h: int, rng: np.random.Generator, scale: str) -> tuple[int, int, int, int]:
    """The part of the photo (x0, y0, x1, y1; may reach outside it in 'strong' zoom-out) that fills the input."""
    if scale == "basic":
        if rng.random() < 0.7:
            fw = rng.uniform(0.45, 1.0)
            fh = float(np.clip(fw * rng.uniform(0.8, 1.25), 0.3, 1.0))
            cw, ch = max(16, int(w * fw)), max(16, int(h * fh))
            x0 = int(rng.integers(0, w - cw + 1))
            y0 = int(rng.integers(0, h - ch + 1))
            return x0, y0, x0 + cw, y0 + ch
        return 0, 0, w, h
    if rng.random() >= 0.8:
        return 0, 0, w, h
    if rng.random() < 0.25:
        fw = rng.uniform(1.0, 2.0)
        fh = float(np.clip(fw * rng.uniform(0.85, 1.15), 1.0, 2.0))
    else:
        fw = rng.uniform(0.3, 1.0)
        fh = float(np.clip(fw * rng.uniform(0.8, 1.25), 0.25, 1.0))
    cw, ch = max(16, int(w * fw)), max(16, int(h * fh))
    x0 = int(rng.integers(min(0, w - cw), max(0, w - cw) + 1))
    y0 = int(rng.integers(min(0, h - ch), max(0, h - ch) + 1))
    return x0, y0, x0 + cw, y0 + ch


def augment(sample: dict[str, Any], size: int, rng: np.random.Generator, train: bool = True,
            min_pixels: int = 12, options: AugmentOptions = BASIC_AUGMENT,
            donors: list[dict[str, Any]] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (image size x size x 3, masks (G, size, size) bool, labels (G,)), stretched to a square.
    ``donors``: samples to cut fruit from for copy-paste (used with ``options.copy_paste``)."""
    img, masks, labels = sample["image"], sample["masks"], sample["labels"]
    h, w = img.shape[:2]
    x0, y0, x1, y1 = 0, 0, w, h
    if train:
        if donors and options.copy_paste > 0 and rng.random() < options.copy_paste:
            img, masks, labels = _paste_fruit(img, masks, labels, donors, rng, min_pixels)
        x0, y0, x1, y1 = _window(w, h, rng, options.scale)
        if options.colour == "basic":
            img = photometric(img, rng)
    # the window's part inside the photo, and where it goes in the output
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    sx, sy = size / (x1 - x0), size / (y1 - y0)
    ox0, oy0 = round((ix0 - x0) * sx), round((iy0 - y0) * sy)
    ox1, oy1 = max(ox0 + 1, round((ix1 - x0) * sx)), max(oy0 + 1, round((iy1 - y0) * sy))
    inner = cv2.resize(img[iy0:iy1, ix0:ix1], (ox1 - ox0, oy1 - oy0), interpolation=cv2.INTER_LINEAR)
    if (ox0, oy0, ox1, oy1) == (0, 0, size, size):
        out_img = inner
    else:
        out_img = np.empty((size, size, 3), np.uint8)
        out_img[:] = np.round(img.reshape(-1, 3).mean(0)).astype(np.uint8)
        out_img[oy0:oy1, ox0:ox1] = inner
    if masks.shape[0]:
        g = masks.shape[0]
        out_m = np.zeros((g, size, size), bool)
        out_m[:, oy0:oy1, ox0:ox1] = _resize_masks(masks[:, iy0:iy1, ix0:ix1], ox1 - ox0, oy1 - oy0)
        keep = out_m.reshape(g, -1).sum(1) >= min_pixels
        out_m, labs = out_m[keep], labels[keep]
    else:
        out_m, labs = np.zeros((0, size, size), bool), labels[:0]
    if train and options.colour == "strong":
        out_img = photometric_strong(out_img, rng, options.hue_deg, options.led_share)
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

    def __init__(self, samples: list[dict[str, Any]], cfg: YolactConfig, seed: int, train: bool = True,
                 augment_options: AugmentOptions = BASIC_AUGMENT):
        self.samples, self.cfg, self.seed, self.train = samples, cfg, seed, train
        self.augment_options = augment_options
        self.anchors = bx.make_anchors(cfg)
        self.epoch = 0
        # copy-paste donors: the samples of the same data set (``source``; all one set when unmarked)
        self._by_source: dict[Any, list[int]] = {}
        for k, smp in enumerate(samples):
            self._by_source.setdefault(smp.get("source"), []).append(k)

    def __len__(self) -> int:
        return len(self.samples)

    def donors(self, i: int, rng: np.random.Generator) -> list[dict[str, Any]]:
        """One or two other samples of the same data set as sample ``i`` (copy-paste sources)."""
        pool = self._by_source[self.samples[i].get("source")]
        if len(pool) < 2:
            return []
        picks = rng.choice(len(pool), size=min(len(pool), 3), replace=False)
        out = [self.samples[pool[int(p)]] for p in picks if self.samples[pool[int(p)]] is not self.samples[i]]
        return out[:int(rng.integers(1, 3))]

    def __getitem__(self, i: int) -> dict[str, Any]:
        rng = np.random.default_rng([self.seed, self.epoch, i])
        opts = self.augment_options
        donors = self.donors(i, np.random.default_rng([self.seed, self.epoch, i, 1])) if self.train and opts.copy_paste > 0 else None
        img, masks, labels = augment(self.samples[i], self.cfg.size, rng, self.train, options=opts, donors=donors)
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
