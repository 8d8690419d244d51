"""``p2ag eval segmentation``: score a segmenter on a COCO-annotated image folder.

Writes ``{"images", "instances", "agnostic": {mask_ap, mask_ap50, mask_ap75, box_ap, box_ap50},
"ripeness": {...} | null, "ms_per_image", "ms_per_image_runtime", "segmenter", ...}``. ``agnostic`` treats every
annotation as one class, ``tomato``. ``ripeness`` scores segmenter + ripeness classifier against
the dataset's classes mapped onto p2ag's labels (built-in rules for Laboro names and red/green,
or ``--class-map``); it is null when no ripeness classifier is available. A YOLACT model
trained with the four ripeness classes (``--classes ripeness``) is scored on its own labels
unless ``--classifier`` names a classifier. The YOLACT segmenter
keeps detections down to a score of 0.05 here (COCO AP integrates over the whole ranking).

``ripeness`` gives each mask one class, the classifier's most likely, at the segmenter's score (what
``p2ag run`` reports). ``ripeness_scored`` (null with a ripeness head) scores the same masks the way COCO
detectors with class probabilities are scored (Mask R-CNN's per-class outputs): each mask once per class
whose probability is at least :data:`SCORED_MIN_P`, at the segmenter's score times that probability, so
a fruit between two classes is ranked in both, with the confidence of each.

Two timings: ``ms_per_image`` is the mean ``segment()`` time of that AP run (score 0.05, up to 100
masks: many more masks to assemble than in use), ``ms_per_image_runtime`` the mean of a second
pass over the same images at the model's own threshold (``runtime_score_threshold``), which is
what ``p2ag run`` pays. A segmenter without a score threshold is timed once (both are the same).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError
from p2ag.choices import LABELS
from p2ag.metrics.coco import coco_ap, has_masks
from p2ag.types import Instances

AP_SCORE_THRESHOLD = 0.05


def _check_gt(gt: dict[str, Any], path: Path) -> None:
    ids = set()
    for im in gt["images"]:
        if not isinstance(im, dict) or "id" not in im or "file_name" not in im:
            raise InputError("every image needs 'id' and 'file_name'", path)
        ids.add(im["id"])
    for a in gt["annotations"]:
        if not isinstance(a, dict) or a.get("image_id") not in ids:
            raise InputError(f"annotation {a.get('id') if isinstance(a, dict) else a!r} refers to no listed image", path)
        if not a.get("segmentation") and not (isinstance(a.get("bbox"), list) and len(a["bbox"]) == 4):
            raise InputError(f"annotation {a.get('id')} has neither a segmentation nor a bbox", path)


def _head_classes(seg) -> list[str] | None:
    """The ripeness classes of a segmenter trained with them (``p2ag train segmenter --classes
    ripeness``): its own labels are then scored instead of the separate classifier's."""
    from p2ag import LABELS

    names = list(getattr(seg, "class_names", None) or [])
    return names if len(names) > 1 and all(n in LABELS for n in names) else None


def _ripeness_classifier(path: Path | None):
    try:
        from p2ag.classification import RipenessClassifier
    except ImportError:
        return None
    try:
        return RipenessClassifier.load(path)
    except InputError:
        if path is not None:
            raise
        return None  # no shipped classifier yet


#: ``ripeness_scored``: the smallest class probability that still puts a mask in that class's ranking.
SCORED_MIN_P = 0.05


def scored_by_class(inst: Instances, probs: np.ndarray, names: tuple[str, ...] | list[str],
                    min_p: float = SCORED_MIN_P) -> tuple[Instances, list[str]]:
    """Each of ``inst``'s masks once per class of ``names`` whose probability (``probs`` (N, C)) is at
    least ``min_p``, scored by the mask's score times that probability: the masks and their class names."""
    rows, cols = np.nonzero(np.asarray(probs) >= min_p)
    if not len(rows):
        return inst[np.zeros(0, np.int64)], []
    out = inst[rows]
    out.scores = (inst.scores[rows] * np.asarray(probs)[rows, cols]).astype(np.float32)
    return out, [names[int(c)] for c in cols]


def evaluate_segmentation(images: Path, annotations: Path, out: Path, segmenter: str = "auto", model: Path | None = None,
                          class_map: Path | None = None, split: str | None = None, threads: int | None = 2,
                          classifier: Path | None = None, max_images: int | None = None, progress: bool = True,
                          illuminant: str = "none") -> dict[str, Any]:
    """Score a segmenter (and classifier) on ``annotations``; ``illuminant`` names a fixed cast of
    :data:`p2ag.colour.ILLUMINANTS` applied to every image before inference."""
    from p2ag.colour import apply_illuminant, illuminant_named
    from p2ag.io.atomic import write_json
    from p2ag.io.splits import laboro_split
    from p2ag.segmentation import make_segmenter
    from p2ag.segmentation.yolact.data import read_coco, read_rgb

    images, annotations = Path(images), Path(annotations)
    if not images.is_dir():
        raise InputError("image folder not found", images)
    if not annotations.is_file():
        raise InputError("annotation file not found", annotations)
    if split not in (None, "train", "val", "all"):
        raise InputError(f"must be train, val or all, got '{split}'", option="split")
    light = illuminant_named(illuminant)
    gt = read_coco(annotations)
    _check_gt(gt, annotations)
    cmap = None
    if class_map is not None:
        from p2ag.io.coco import load_class_map

        cmap = load_class_map(class_map)
    chosen = [im for im in gt["images"] if split in (None, "all") or laboro_split(im["file_name"]) == split]
    if max_images:
        chosen = chosen[:max_images]
    if not chosen:
        raise InputError(f"no images to evaluate (split '{split}')", annotations)
    for im in chosen:
        if not (images / im["file_name"]).is_file():
            raise InputError(f"image '{im['file_name']}' listed in {annotations.name} is missing", images / im["file_name"])
    from p2ag.pipeline import resolve_segmenter_name

    seg = make_segmenter(resolve_segmenter_name(segmenter, model), model, threads)
    runtime_threshold = getattr(seg, "score_threshold", None)
    if runtime_threshold is not None:
        seg.score_threshold = AP_SCORE_THRESHOLD
    head = _head_classes(seg) if classifier is None else None
    clf = None if head else _ripeness_classifier(classifier)
    preds, labels, times = {}, {}, []
    scored: dict[Any, tuple[Instances, list[str]]] = {}
    ids = [im["id"] for im in chosen]
    from rich.progress import Progress

    with Progress(transient=True, disable=not progress) as bar:
        task = bar.add_task(f"eval {seg.name}", total=len(chosen))
        for im in chosen:
            rgb = read_rgb(images / im["file_name"])
            if ("width" in im and im["width"] != rgb.shape[1]) or ("height" in im and im["height"] != rgb.shape[0]):
                raise InputError(f"image is {rgb.shape[1]}x{rgb.shape[0]} but the annotations say "
                                 f"{im.get('width')}x{im.get('height')}", images / im["file_name"])
            if light.name != "none":
                rgb = apply_illuminant(rgb, light)
            t0 = time.perf_counter()
            inst = seg.segment(rgb)
            times.append(time.perf_counter() - t0)
            preds[im["id"]] = inst
            if head and len(inst):
                labels[im["id"]] = [head[int(c)] for c in inst.class_ids]
            elif clf is not None and len(inst):
                labels[im["id"]], probs = clf.predict(rgb, inst)
                scored[im["id"]] = scored_by_class(inst, probs, LABELS)
            bar.advance(task)
        runtime_times = times
        if runtime_threshold is not None and runtime_threshold != AP_SCORE_THRESHOLD:
            seg.score_threshold = runtime_threshold
            runtime_times = []
            task = bar.add_task(f"time {seg.name} at score {runtime_threshold:g}", total=len(chosen))
            for im in chosen:
                rgb = read_rgb(images / im["file_name"])
                if light.name != "none":
                    rgb = apply_illuminant(rgb, light)
                t0 = time.perf_counter()
                seg.segment(rgb)
                runtime_times.append(time.perf_counter() - t0)
                bar.advance(task)
            seg.score_threshold = AP_SCORE_THRESHOLD
    agnostic = coco_ap(gt, preds, ids)
    ripeness = ripeness_scored = None
    if clf is not None or head:
        from p2ag.io.coco import map_category

        def gt_class(name: str) -> str | None:
            try:
                return map_category(name, cmap)
            except KeyError:
                raise InputError(f"class '{name}' maps to no ripeness label (give `class_map`)", annotations, mentions=("class_map",)) from None

        inv = {id(p): k for k, p in preds.items()}

        def pred_class(inst, i: int) -> str | None:
            return labels[inv[id(inst)]][i]

        ripeness = coco_ap(gt, preds, ids, gt_class=gt_class, pred_class=pred_class)
        if scored:
            spreds = {k: v[0] for k, v in scored.items()}
            sinv = {id(p): k for k, p in spreds.items()}
            ripeness_scored = coco_ap(gt, spreds, ids, gt_class=gt_class,
                                      pred_class=lambda inst, i: scored[sinv[id(inst)]][1][i])
    wanted = set(ids)
    report = {
        "images": len(ids),
        "instances": sum(1 for a in gt["annotations"] if a["image_id"] in wanted and not a.get("iscrowd", 0)),
        "agnostic": agnostic,
        "ripeness": ripeness,
        "ripeness_scored": ripeness_scored,
        "ms_per_image": round(1000.0 * float(np.mean(times)), 2),
        "ms_per_image_runtime": round(1000.0 * float(np.mean(runtime_times)), 2),
        "runtime_score_threshold": runtime_threshold,
        "segmenter": seg.name,
        "model": str(getattr(seg, "path", "")) or None,
        "classifier": "segmenter's ripeness head" if head else getattr(clf, "name", None),
        "split": split or "all",
        "illuminant": light.name,
        "masks_in_annotations": has_masks({"annotations": [a for a in gt["annotations"] if a["image_id"] in wanted]}),
        "score_threshold": getattr(seg, "score_threshold", None),
        "threads": threads,
    }
    write_json(out, report)
    return report
