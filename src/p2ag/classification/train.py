"""Training: scikit-learn fits, converted into numpy :class:`RipenessClassifier` models.

Every model is a pipeline of a standard scaler and the classifier; class balance is handled on
purpose: sample weights that give every class the same total weight (and, given the data source
of each crop, every source the same share of a class) for LR and SVM, and a sample of at most
``knn_per_class`` training points of each class, drawn with those weights, for kNN.  No scikit-learn object is kept: the
fitted numbers are copied into plain arrays (see :mod:`p2ag.classification.model`).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
from typing import Any

import warnings

import numpy as np

from p2ag import LABELS
from p2ag.classification.model import KINDS, RipenessClassifier
from p2ag.errors import InputError

DEFAULTS: dict[str, dict[str, Any]] = {
    "lr": {"C": 1.0},
    "svm": {"C": 10.0},
    "knn": {"k": 7, "knn_per_class": 400},
}


def balanced_weights(y: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """Sample weights that give every class the same total weight and, within a class, every
    group (data source) the same share: ``w = N / (C * S_c * n_cs)``, ``S_c`` the number of sources
    holding class c and ``n_cs`` the crops of class c from source s."""
    y = np.asarray(y)
    groups = np.zeros(y.size, np.int64) if groups is None else np.asarray(groups)
    w = np.zeros(y.size, np.float64)
    classes = np.unique(y)
    for c in classes:
        in_c = y == c
        srcs = np.unique(groups[in_c])
        for g in srcs:
            cell = in_c & (groups == g)
            w[cell] = y.size / (classes.size * srcs.size * cell.sum())
    return w


def _scaler(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(axis=0)
    scale = X.std(axis=0)
    scale = np.where(scale < 1e-6, 1.0, scale)  # constant features (e.g. always-grey corners)
    return mean.astype(np.float32), scale.astype(np.float32)


def fit_model(
    kind: str,
    X: np.ndarray,
    y: np.ndarray,
    feature_set: str,
    seed: int = 0,
    meta: dict[str, Any] | None = None,
    quantize: bool = True,
    groups: np.ndarray | None = None,
    **options: Any,
) -> RipenessClassifier:
    """Fit an ``lr``, ``svm`` or ``knn`` model on features X (N, D) and labels y (indices into LABELS).

    ``groups`` (one source id per crop) balances sources within each class as well as the classes
    (see :func:`balanced_weights`); without it only the classes are balanced.
    ``quantize`` stores SVM support vectors and kNN points as float16 (half the bytes; the model
    in memory is the quantised one, so saving and loading changes nothing).
    """
    if kind not in KINDS:
        raise InputError(f"unknown model kind {kind!r}; use one of {', '.join(KINDS)}")
    X = np.asarray(X, np.float32)
    y = np.asarray(y, np.int64)
    classes = np.unique(y)
    if classes.size < 2:
        raise InputError(f"training needs crops of at least two classes; got only {[LABELS[i] for i in classes]}")
    opts = {**DEFAULTS[kind], **options}
    mean, scale = _scaler(X)
    Z = (X.astype(np.float64) - mean) / scale
    yi = np.searchsorted(classes, y)  # 0..C-1
    weights = balanced_weights(yi, groups)
    info = dict(meta or {})
    info.update({"kind": kind, "feature_set": feature_set, "options": opts, "seed": seed,
                 "trained_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                 "train_counts": {LABELS[c]: int((y == c).sum()) for c in classes}})
    if kind == "lr":
        from sklearn.linear_model import LogisticRegression

        lr = LogisticRegression(C=float(opts["C"]), max_iter=3000, random_state=seed)
        lr.fit(Z, yi, sample_weight=weights)
        coef, icpt = lr.coef_.astype(np.float32), lr.intercept_.astype(np.float32)
        if classes.size == 2:  # sigmoid(w.z + b) == softmax([0, w.z + b])
            coef = np.vstack([np.zeros_like(coef), coef])
            icpt = np.concatenate([[0.0], icpt]).astype(np.float32)
        params = {"coef": coef, "intercept": icpt}
    elif kind == "svm":
        from sklearn.svm import SVC

        svc = SVC(C=float(opts["C"]), kernel="rbf", gamma="scale", probability=True, random_state=seed)
        with warnings.catch_warnings():  # SVC(probability=True) is deprecated from 1.9 (still exact here)
            warnings.simplefilter("ignore", FutureWarning)
            svc.fit(Z, yi, sample_weight=weights)
            prob_a, prob_b = svc.probA_, svc.probB_
        sv = svc.support_vectors_.astype(np.float16 if quantize else np.float32)
        params = {
            "support_vectors": sv,
            "dual_coef": svc._dual_coef_.astype(np.float32),
            "intercept": svc._intercept_.astype(np.float32),
            "n_support": svc.n_support_.astype(np.int64),
            "gamma": np.array(float(svc._gamma)),
            "prob_a": np.asarray(prob_a, np.float64),
            "prob_b": np.asarray(prob_b, np.float64),
        }
    else:
        rng = np.random.default_rng(seed)
        per = int(opts["knn_per_class"])
        keep = []
        for c in range(classes.size):
            idx = np.flatnonzero(yi == c)
            if idx.size > per:  # sample by weight: sources share each class equally
                pw = weights[idx] / weights[idx].sum()
                idx = np.sort(rng.choice(idx, per, replace=False, p=pw))
            keep.append(idx)
        keep = np.concatenate(keep)
        k = int(min(int(opts["k"]), keep.size))
        params = {
            "points": Z[keep].astype(np.float16 if quantize else np.float32),
            "point_classes": yi[keep].astype(np.uint8),
            "k": np.array(k),
        }
        info["knn_points"] = int(keep.size)
    return RipenessClassifier(kind, feature_set, classes, mean, scale, params, info)


def fit_classifier(
    kind: str,
    X: np.ndarray,
    y: np.ndarray,
    feature_set: str,
    damage_only: np.ndarray | None = None,
    groups: np.ndarray | None = None,
    two_stage: bool = False,
    seed: int = 0,
    meta: dict[str, Any] | None = None,
    **options: Any,
) -> RipenessClassifier:
    """Fit the ripeness classifier: one four-class model, or (``two_stage``, when there are
    rotten crops) a rotten gate and a ripeness model.

    Two-stage (see :mod:`p2ag.classification.model`): the main model learns ripe / half_ripe /
    unripe from the crops that speak of ripeness (not ``damage_only``, not rotten); the gate
    learns rotten vs sound from every crop.  ``damage_only`` marks crops whose label says only
    "sound" or "damaged" (tomato-ok-ng: OK is mapped to ripe, but an OK fruit may be of any
    colour).  ``groups`` (source id per crop) balances the sources within each class.
    """
    y = np.asarray(y, np.int64)
    rot = LABELS.index("rotten")
    damage_only = np.zeros(y.size, bool) if damage_only is None else np.asarray(damage_only, bool)
    main_sel = ~damage_only & (y != rot)
    if two_stage and (y == rot).any() and (y != rot).any() and np.unique(y[main_sel]).size >= 2:
        g = None if groups is None else np.asarray(groups)
        main = fit_model(kind, X[main_sel], y[main_sel], feature_set, seed=seed, meta=meta,
                         groups=None if g is None else g[main_sel], **options)
        gate = fit_model(kind, X, np.where(y == rot, rot, 0), feature_set, seed=seed, groups=g, **options)
        info = dict(main.meta)
        info["two_stage"] = True
        info["gate_train_counts"] = {"sound": int((y != rot).sum()), "rotten": int((y == rot).sum())}
        return dataclasses.replace(main, gate=gate, meta=info)
    return fit_model(kind, X, y, feature_set, seed=seed, meta=meta, groups=groups, **options)
