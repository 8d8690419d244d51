"""Evaluation of ripeness models on ground-truth crops: accuracy, macro-F1, confusion, speed.

``us_per_crop`` is the time to classify one crop, feature extraction (crop, mask, resize,
features) plus the model, measured on this machine; reading the photo and decoding the
annotation's mask are not counted (the pipeline has both in memory already).  ``macro_f1`` is the
mean F1 over the classes present in the ground truth.  When the ground truth holds ``rotten``
fruit, ``rotten_vs_sound`` gives the two-class view: is a damaged fruit told from a sound one
(any other label counts as sound)?
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from p2ag import LABELS
from p2ag.classification.data import CropSet
from p2ag.classification.model import KINDS, RipenessClassifier, shipped_model_path
from p2ag.errors import InputError


def resolve_models(spec: str) -> dict[str, RipenessClassifier]:
    """``lr|svm|knn`` (shipped), ``all`` (the three shipped) or a model file path."""
    if spec == "all":
        kinds = list(KINDS)
    elif spec in KINDS:
        kinds = [spec]
    else:
        clf = RipenessClassifier.load(Path(spec))
        return {clf.name: clf}
    out: dict[str, RipenessClassifier] = {}
    for k in kinds:
        clf = RipenessClassifier.load(shipped_model_path(k))
        out[k] = clf
    return out


def metrics(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Accuracy, macro-F1 (over classes present in y_true), per-class numbers, 4x4 confusion."""
    y_true = np.asarray(y_true, np.int64)
    y_pred = np.asarray(y_pred, np.int64)
    k = len(LABELS)
    conf = np.zeros((k, k), np.int64)
    np.add.at(conf, (y_true, y_pred), 1)
    per_class: dict[str, dict[str, float | int]] = {}
    f1s = []
    for i, lab in enumerate(LABELS):
        tp = int(conf[i, i])
        support = int(conf[i].sum())
        predicted = int(conf[:, i].sum())
        prec = tp / predicted if predicted else 0.0
        rec = tp / support if support else 0.0
        f1 = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
        per_class[lab] = {"precision": round(prec, 4), "recall": round(rec, 4), "f1": round(f1, 4), "support": support}
        if support:
            f1s.append(f1)
    n = int(y_true.size)
    out: dict[str, Any] = {
        "accuracy": round(float((y_true == y_pred).mean()), 4) if n else None,
        "macro_f1": round(float(np.mean(f1s)), 4) if f1s else None,
        "per_class": per_class,
        "confusion": conf.tolist(),
        "labels": list(LABELS),
    }
    r = LABELS.index("rotten")
    if n and (y_true == r).any() and (y_true != r).any():
        t, p = y_true == r, y_pred == r
        out["rotten_vs_sound"] = {
            "accuracy": round(float((t == p).mean()), 4),
            "rotten_recall": round(float(p[t].mean()), 4),
            "sound_recall": round(float((~p[~t]).mean()), 4),
        }
    return out


def time_model(clf: RipenessClassifier, X: np.ndarray, repeats: int = 3) -> float:
    """Best-of-``repeats`` seconds per crop of the model alone, on a batch."""
    if len(X) == 0:
        return 0.0
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        clf.predict_proba_features(X)
        best = min(best, time.perf_counter() - t)
    return best / len(X)


def evaluate(models: Mapping[str, RipenessClassifier], crops: CropSet | Mapping[str, CropSet]) -> dict[str, Any]:
    """The ``models`` section of ``p2ag eval classification``'s report.  ``crops`` may map each
    white balance to the crops' features computed after it: every model reads its own."""
    out: dict[str, Any] = {}
    by_wb = crops if isinstance(crops, Mapping) else None
    for key, clf in models.items():
        if by_wb is not None:
            if clf.white_balance not in by_wb:
                raise ValueError(f"no features were extracted with white balance {clf.white_balance}")
            crops = by_wb[clf.white_balance]
        elif clf.white_balance != "none":
            raise ValueError(f"{clf.name} white-balances: give crops extracted with {clf.white_balance}")
        if clf.feature_set not in crops.features:
            raise ValueError(f"no {clf.feature_set} features were extracted")
        X = crops.features[clf.feature_set]
        probs = clf.predict_proba_features(X)
        pred = probs.argmax(axis=1) if len(X) else np.zeros(0, np.int64)
        res = {"name": clf.name, "model": str(clf.path) if clf.path else None}
        res.update(metrics(crops.y, pred))
        model_s = time_model(clf, X)
        feat_s = crops.feature_seconds.get(clf.feature_set, 0.0) / max(len(crops), 1)
        res["model_bytes"] = int(clf.path.stat().st_size) if clf.path else len(clf.to_bytes())
        res["us_per_crop"] = round(1e6 * (feat_s + model_s), 2)
        res["us_per_crop_features"] = round(1e6 * feat_s, 2)
        res["us_per_crop_model"] = round(1e6 * model_s, 2)
        out[key] = res
    return out


def report(models: Mapping[str, RipenessClassifier], crops: CropSet | Mapping[str, CropSet],
           extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The whole JSON report: crop counts, then one entry per model (``crops``: see :func:`evaluate`)."""
    sets = crops
    crops = next(iter(crops.values())) if isinstance(crops, Mapping) else crops
    if len(crops) == 0:
        raise InputError("no crops to evaluate (no annotation maps to a label on this split)")
    rep: dict[str, Any] = {
        "crops": len(crops),
        "skipped": int(crops.skipped),
        "crops_from_masks": int(crops.from_mask.sum()) if crops.from_mask is not None else None,
        "counts": crops.counts(),
        **dict(extra or {}),
        "models": evaluate(models, sets),
    }
    return rep
