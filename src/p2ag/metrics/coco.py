"""COCO mask and box AP with pycocotools (the COCO reference implementation).

:func:`coco_ap` scores predicted :class:`~p2ag.types.Instances` per image against a COCO
ground truth, either class-agnostic (every annotation and prediction is one class, ``tomato``)
or with a mapping of dataset categories and predicted labels onto shared class names.
"""

from __future__ import annotations

import contextlib
import copy
import io
from typing import Any, Callable, Mapping

import numpy as np

from p2ag.types import Instances

METRIC_KEYS = ("mask_ap", "mask_ap50", "mask_ap75", "box_ap", "box_ap50")


def has_masks(gt: Mapping[str, Any]) -> bool:
    """Whether the annotations carry segmentations (else only box metrics can be computed)."""
    anns = gt.get("annotations", [])
    return bool(anns) and all(bool(a.get("segmentation")) for a in anns)


def _encode(mask: np.ndarray) -> dict[str, Any]:
    from pycocotools import mask as mask_util

    rle = mask_util.encode(np.asfortranarray(mask.astype(np.uint8)))
    rle["counts"] = rle["counts"].decode("ascii")
    return rle


def coco_ap(gt: Mapping[str, Any], predictions: Mapping[Any, Instances], image_ids: list[Any] | None = None,
            gt_class: Callable[[str], str | None] | None = None,
            pred_class: Callable[[Instances, int], str | None] | None = None) -> dict[str, float | None]:
    """Mask and box AP (COCO: AP@[.5:.95], AP50, AP75) of ``predictions`` {image_id: Instances}.

    Class-agnostic when ``gt_class`` and ``pred_class`` are None. Otherwise ``gt_class(category
    name)`` and ``pred_class(instances, i)`` give a class name (or None: the annotation becomes
    an ignored crowd region / the prediction is dropped). Images in ``image_ids`` (default: all
    images of ``gt``) without a prediction count as predicting nothing. When the ground truth
    has no masks the mask metrics are None.
    """
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    image_ids = list(image_ids) if image_ids is not None else [im["id"] for im in gt["images"]]
    wanted = set(image_ids)
    cat_names = {c["id"]: c.get("name", str(c["id"])) for c in gt.get("categories", [])}
    if gt_class is None:
        names = ["tomato"]
    else:
        names = sorted({n for n in (gt_class(v) for v in cat_names.values()) if n is not None})
        if pred_class is not None:
            for iid, inst in predictions.items():
                for i in range(len(inst)):
                    n = pred_class(inst, i)
                    if n is not None and n not in names:
                        names.append(n)
    name_to_id = {n: i + 1 for i, n in enumerate(names)}
    masks_ok = has_masks(gt)
    anns = []
    for k, a in enumerate(gt["annotations"]):
        if a.get("image_id") not in wanted:
            continue
        b = copy.deepcopy(a)
        b["id"] = k + 1
        if gt_class is None:
            b["category_id"] = 1
        else:
            n = gt_class(cat_names.get(a.get("category_id"), ""))
            if n is None:
                b["category_id"] = 1
                b["iscrowd"] = 1  # unmapped class: neither a hit nor a miss
            else:
                b["category_id"] = name_to_id[n]
        if "area" not in b and "bbox" in b:
            b["area"] = float(b["bbox"][2] * b["bbox"][3])
        b.setdefault("iscrowd", 0)
        if not masks_ok:
            b.pop("segmentation", None)
        anns.append(b)
    images = [{k: im[k] for k in ("id", "width", "height", "file_name") if k in im} for im in gt["images"] if im["id"] in wanted]
    gt_d = {"images": images, "annotations": anns, "categories": [{"id": i, "name": n} for n, i in name_to_id.items()]}
    dets_segm, dets_box = [], []
    for iid in image_ids:
        inst = predictions.get(iid)
        if inst is None:
            continue
        for i in range(len(inst)):
            if pred_class is None:
                cid = 1
            else:
                n = pred_class(inst, i)
                if n is None:
                    continue
                cid = name_to_id[n]
            x1, y1, x2, y2 = (float(v) for v in inst.boxes[i])
            d = {"image_id": iid, "category_id": cid, "score": float(inst.scores[i]), "bbox": [x1, y1, x2 - x1, y2 - y1]}
            dets_box.append(dict(d))
            if masks_ok:
                dets_segm.append({**d, "segmentation": _encode(inst.masks[i])})
    result: dict[str, float | None] = {k: None for k in METRIC_KEYS}
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = gt_d
        coco_gt.createIndex()
        for iou_type, dets in (("segm", dets_segm), ("bbox", dets_box)):
            if iou_type == "segm" and not masks_ok:
                continue
            if not dets:
                stats = np.zeros(12)
            else:
                coco_dt = coco_gt.loadRes(dets)
                ev = COCOeval(coco_gt, coco_dt, iou_type)
                ev.params.imgIds = image_ids
                ev.evaluate()
                ev.accumulate()
                ev.summarize()
                stats = np.maximum(ev.stats, 0.0)
            if iou_type == "segm":
                result.update(mask_ap=float(stats[0]), mask_ap50=float(stats[1]), mask_ap75=float(stats[2]))
            else:
                result.update(box_ap=float(stats[0]), box_ap50=float(stats[1]))
    return {k: (None if v is None else round(v, 4)) for k, v in result.items()}
