"""Crops from annotated photos: a COCO file plus its image folder, filtered by split.

A source is ``COCO_JSON:IMAGE_DIR``.  Crops come from each annotation's mask (polygon/RLE) or,
when it has none, from its box (see :mod:`p2ag.classification.features`).  The split of a photo
is the project's fixed one: :func:`p2ag.io.splits.okng_split` for tomato-ok-ng (a file whose
used classes are OK/NG) and :func:`p2ag.io.splits.laboro_split` for every other file.  A source
marked ``whole`` (e.g. Laboro extra-640, which is train-only) is used entire whatever the split.
``skipped`` counts the annotations of the whole file whose class maps to null.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

from p2ag import LABELS
from p2ag.classification.features import FOLIAGE_SETS, balanced_image, foliage_reference, fruit_features, single_threaded_cv
from p2ag.colour import Illuminant, apply_illuminant, random_illuminant
from p2ag.errors import InputError
from p2ag.io.coco import OK_NG_MAP, CocoDataset
from p2ag.io.frames import read_rgb
from p2ag.io.splits import laboro_split, okng_split

SPLITS = ("train", "val", "all")


@dataclass
class Source:
    """One annotated image set."""

    annotations: Path
    images: Path
    whole: bool = False  # use every photo whatever the split (train-only sets)

    @classmethod
    def parse(cls, spec: str, whole: bool = False) -> "Source":
        """``COCO_JSON:IMAGE_DIR`` (the last ':' separates them)."""
        if ":" not in spec:
            raise InputError(f"must be COCO_JSON:IMAGE_DIR, got {spec!r}", option="data")
        ann, img = spec.rsplit(":", 1)
        src = cls(Path(ann), Path(img), whole)
        if not src.images.is_dir():
            raise InputError("image folder not found", src.images)
        return src

    def __str__(self) -> str:
        return f"{self.annotations}:{self.images}"


@dataclass
class CropSet:
    """Feature vectors of many crops, for one or more feature sets."""

    features: dict[str, np.ndarray]  # feature set -> (N, D) float32
    y: np.ndarray  # (N,) int indices into LABELS
    groups: list[str] = field(default_factory=list)  # photo file name of each crop
    from_mask: np.ndarray | None = None  # (N,) bool: crop from a mask (else a box)
    skipped: int = 0  # annotations whose class maps to null
    sources: list[dict] = field(default_factory=list)
    feature_seconds: dict[str, float] = field(default_factory=dict)  # total extraction time per feature set
    damage_only: np.ndarray | None = None  # (N,) bool: label says only sound/damaged (OK/NG)
    source_ids: np.ndarray | None = None  # (N,) int: which source each crop came from

    def __len__(self) -> int:
        return int(self.y.size)

    def counts(self) -> dict[str, int]:
        return {LABELS[i]: int((self.y == i).sum()) for i in range(len(LABELS)) if (self.y == i).any()}

    @staticmethod
    def concat(sets: Iterable["CropSet"]) -> "CropSet":
        sets = list(sets)
        keys = sets[0].features.keys() if sets else []
        return CropSet(
            {k: np.concatenate([s.features[k] for s in sets]) for k in keys},
            np.concatenate([s.y for s in sets]) if sets else np.zeros(0, np.int64),
            [g for s in sets for g in s.groups],
            np.concatenate([s.from_mask for s in sets]) if sets else np.zeros(0, bool),
            sum(s.skipped for s in sets),
            [d for s in sets for d in s.sources],
            {k: sum(s.feature_seconds.get(k, 0.0) for s in sets) for k in keys},
            np.concatenate([s.damage_only if s.damage_only is not None else np.zeros(len(s), bool) for s in sets]) if sets else np.zeros(0, bool),
            np.concatenate([np.full(len(s), i, np.int64) for i, s in enumerate(sets)]) if sets else np.zeros(0, np.int64),
        )


def split_function(ds: CocoDataset) -> Callable[[str], str]:
    """The project's split rule for the photos of ``ds``."""
    used = {ds.category_names[c] for c in ds.category_labels}
    if used and all(n.upper() in OK_NG_MAP for n in used):
        return okng_split
    return laboro_split


def load_crops(
    source: Source,
    feature_sets: Iterable[str],
    split: str = "all",
    class_map: Mapping[str, str | None] | None = None,
    ok_ng: bool = False,
    progress: Callable[[int, int], None] | None = None,
    transform: Callable[[np.ndarray], np.ndarray] | None = None,
    white_balance: str = "none",
    illuminant_copies: int = 0,
    seed: int = 0,
    narrow_band_share: float = 0.0,
) -> CropSet:
    """Feature vectors of every mapped annotation of ``source`` on ``split`` (train|val|all).

    ``transform`` (RGB uint8 -> RGB uint8 of the same size, e.g. a colour cast) is applied to every
    photo before its crops are cut.  ``illuminant_copies`` adds that many copies of every crop, each
    photo seen under a random light (:func:`augmentation_lights`: training augmentation); then the
    per-image ``white_balance`` (see :mod:`p2ag.classification.features`) comes before the features;
    ``narrow_band_share`` of those lights are narrow-band LED grow lights (:func:`p2ag.colour.narrow_band_led`).
    ``feature_seconds`` includes the white balance's share."""
    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}; use one of {', '.join(SPLITS)}")
    feature_sets = list(feature_sets)
    ds = CocoDataset.load(source.annotations, class_map=class_map, ok_ng=ok_ng)
    rule = split_function(ds)
    damage = rule is okng_split
    feats: dict[str, list[np.ndarray]] = {k: [] for k in feature_sets}
    ys: list[int] = []
    groups: list[str] = []
    from_mask: list[bool] = []
    seconds = {k: 0.0 for k in feature_sets}
    images = [im for im in ds.images if ds.annotations(im.id)]
    if split != "all" and not source.whole:
        images = [im for im in images if rule(im.file_name) == split]
    with single_threaded_cv():
        _crop_loop(ds, images, source, feature_sets, feats, ys, groups, from_mask, seconds, progress, transform,
                   white_balance, illuminant_copies, seed, narrow_band_share)
    from p2ag.classification.features import feature_dim

    return CropSet(
        {k: (np.stack(v) if v else np.zeros((0, feature_dim(k)), np.float32)) for k, v in feats.items()},
        np.asarray(ys, np.int64),
        groups,
        np.asarray(from_mask, bool),
        ds.skipped,
        [{"annotations": str(source.annotations), "images": str(source.images), "split": "all" if source.whole else split,
          "photos": len(images), "crops": len(ys), "licence": ds.licence}],
        seconds,
        np.full(len(ys), damage, bool),
        np.zeros(len(ys), np.int64),
    )


def _crop_loop(ds, images, source, feature_sets, feats, ys, groups, from_mask, seconds, progress, transform=None,  # noqa: ANN001
               white_balance: str = "none", copies: int = 0, seed: int = 0, narrow_band_share: float = 0.0) -> None:
    """The body of :func:`load_crops`: read each photo, crop every annotation, time the features."""
    for n, im in enumerate(images):
        path = ds.image_path(im, source.images)
        rgb = read_rgb(path)
        if rgb.shape[:2] != (im.height, im.width):
            raise InputError(f"image is {rgb.shape[1]}x{rgb.shape[0]} but {source.annotations.name} says {im.width}x{im.height}", path)
        if transform is not None:
            rgb = transform(rgb)
        anns = ds.annotations(im.id)
        masks = [ds.mask(ann) for ann in anns]
        boxes = np.array([ann.bbox_xyxy for ann in anns], np.float64).reshape(-1, 4)
        for variant in [rgb] + [apply_illuminant(rgb, light) for light in augmentation_lights(im.file_name, copies, seed,
                                                                                                  narrow_band_share)]:
            t = time.perf_counter()
            variant = balanced_image(variant, white_balance, masks, boxes)
            ref = foliage_reference(variant, masks, boxes) if any(k in FOLIAGE_SETS for k in feature_sets) else None
            balance_s = (time.perf_counter() - t) / max(len(anns), 1)
            for ann, mask in zip(anns, masks):
                for k in feature_sets:
                    t = time.perf_counter()
                    feats[k].append(fruit_features(variant, mask, ann.bbox_xyxy, k, ref))
                    seconds[k] += time.perf_counter() - t + balance_s
                ys.append(LABELS.index(ann.label))
                groups.append(im.file_name)
                from_mask.append(mask is not None)
        if progress is not None:
            progress(n + 1, len(images))


def augmentation_lights(name: str, copies: int, seed: int = 0, narrow_band_share: float = 0.0) -> list[Illuminant]:
    """The ``copies`` random lights (:func:`p2ag.colour.random_illuminant`, ``narrow_band_share`` of
    them narrow-band LED lights) of the photo ``name``: the same for a given name and seed whatever
    order the photos are read in."""
    if copies <= 0:
        return []
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return [random_illuminant(rng, narrow_band_share=narrow_band_share) for _ in range(copies)]
