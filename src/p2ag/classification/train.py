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
    white_balance: str = "none",
    sample_weight: np.ndarray | None = None,
    **options: Any,
) -> RipenessClassifier:
    """Fit an ``lr``, ``svm`` or ``knn`` model on features X (N, D) and labels y (indices into LABELS).

    ``white_balance`` is recorded in the model: the per-image white balance the features X were
    computed after (the model applies it at predict time).  ``sample_weight`` (N,) multiplies the
    balanced weights (e.g. to up-weight a user's own calibration crops).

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
    if sample_weight is not None:
        weights = weights * np.asarray(sample_weight, np.float64).reshape(-1)
    info = dict(meta or {})
    info.update({"kind": kind, "feature_set": feature_set, "white_balance": white_balance, "options": opts, "seed": seed,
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
    return RipenessClassifier(kind, feature_set, classes, mean, scale, params, info, white_balance=white_balance)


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
    white_balance: str = "none",
    sample_weight: np.ndarray | None = None,
    **options: Any,
) -> RipenessClassifier:
    """Fit the ripeness classifier: one four-class model, or (``two_stage``, when there are
    rotten crops) a rotten gate and a ripeness model (``white_balance``, ``sample_weight``: see
    :func:`fit_model`).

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
        sw = None if sample_weight is None else np.asarray(sample_weight, np.float64)
        main = fit_model(kind, X[main_sel], y[main_sel], feature_set, seed=seed, meta=meta,
                         groups=None if g is None else g[main_sel], white_balance=white_balance,
                         sample_weight=None if sw is None else sw[main_sel], **options)
        gate = fit_model(kind, X, np.where(y == rot, rot, 0), feature_set, seed=seed, groups=g, sample_weight=sw, **options)
        info = dict(main.meta)
        info["two_stage"] = True
        info["gate_train_counts"] = {"sound": int((y != rot).sum()), "rotten": int((y == rot).sum())}
        return dataclasses.replace(main, gate=gate, meta=info)
    return fit_model(kind, X, y, feature_set, seed=seed, meta=meta, groups=groups, white_balance=white_balance,
                     sample_weight=sample_weight, **options)


def calibrate(
    base: RipenessClassifier,
    X: np.ndarray,
    y: np.ndarray,
    strength: float = 1.0,
    meta: dict[str, Any] | None = None,
) -> RipenessClassifier:
    """Adapt a trained LR model to a few labelled crops from a new camera or light (X (N, D) computed
    with ``base``'s feature set and white balance, y indices into LABELS).

    The new coefficients minimise the class-balanced cross-entropy on the crops plus a pull back
    towards the base model's: ``strength / 2 * (|W - W0|^2 + |b - b0|^2)``.  The base model's
    standardiser, classes and white balance are kept, so a class missing from the crops stays
    close to what the base model knew; a small ``strength`` trusts the crops more.  A two-stage
    model's rotten gate is kept as it is (the crops adapt the ripeness part).
    """
    from scipy.optimize import minimize

    if base.kind != "lr":
        raise InputError(f"calibration adapts an LR model; {base.name} is {base.kind}")
    if not strength > 0:
        raise InputError(f"the calibration strength must be positive, got {strength}")
    X = np.asarray(X, np.float64).reshape(-1, base.scaler_mean.size)
    y = np.asarray(y, np.int64).reshape(-1)
    known = base.classes.tolist()
    if base.gate is not None:  # rotten crops speak to the gate, which stays as it is
        sel = y != LABELS.index("rotten")
        X, y = X[sel], y[sel]
    unknown = sorted({LABELS[c] for c in y.tolist()} - {LABELS[c] for c in known})
    if unknown:
        raise InputError(f"calibration crops hold classes the model does not know: {', '.join(unknown)}")
    if y.size == 0:
        raise InputError("no calibration crops")
    Z = (X - base.scaler_mean.astype(np.float64)) / base.scaler_scale.astype(np.float64)
    yi = np.searchsorted(np.asarray(known), y)
    w = balanced_weights(yi)  # sums to the number of crops: more crops, more trust
    W0 = base.params["coef"].astype(np.float64)
    b0 = base.params["intercept"].astype(np.float64)
    c, d = W0.shape
    onehot = np.eye(c)[yi]

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        W, b = theta[: c * d].reshape(c, d), theta[c * d :]
        z = Z @ W.T + b
        z = z - z.max(axis=1, keepdims=True)
        logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
        p = np.exp(logp)
        ce = -float((w * (onehot * logp).sum(axis=1)).sum())
        g = (p - onehot) * w[:, None]
        dW, db = g.T @ Z + strength * (W - W0), g.sum(axis=0) + strength * (b - b0)
        reg = 0.5 * strength * (float(((W - W0) ** 2).sum()) + float(((b - b0) ** 2).sum()))
        return ce + reg, np.concatenate([dW.reshape(-1), db])

    res = minimize(loss, np.concatenate([W0.reshape(-1), b0]), jac=True, method="L-BFGS-B", options={"maxiter": 500})
    W, b = res.x[: c * d].reshape(c, d), res.x[c * d :]
    info = dict(base.meta)
    info["calibration"] = {**dict(meta or {}), "crops": int(y.size), "strength": float(strength),
                           "counts": {LABELS[k]: int((y == k).sum()) for k in np.unique(y)},
                           "base_trained_utc": base.meta.get("trained_utc"),
                           "calibrated_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}
    params = {"coef": W.astype(np.float32), "intercept": b.astype(np.float32)}
    return dataclasses.replace(base, params=params, meta=info, path=None)
