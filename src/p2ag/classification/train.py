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
from threadpoolctl import threadpool_limits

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
    clip_quantile: float | None = None,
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
    ``clip_quantile`` q (0 <= q < 0.5) makes a clipping model (format v3): the bounds of every
    standardised feature are its q and 1 - q quantiles over the training crops (0: their minimum and
    maximum), the training crops are clipped to them before the fit, and so is every crop the model
    reads (:meth:`RipenessClassifier.standardise`).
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
    clip = None
    if clip_quantile is not None:
        if not 0.0 <= clip_quantile < 0.5:
            raise InputError(f"the clip quantile must be at least 0 and below 0.5, got {clip_quantile}")
        clip = clip_bounds(Z, clip_quantile)
        Z = np.clip(Z, clip[0].astype(np.float64), clip[1].astype(np.float64))
    yi = np.searchsorted(classes, y)  # 0..C-1
    weights = balanced_weights(yi, groups)
    if sample_weight is not None:
        weights = weights * np.asarray(sample_weight, np.float64).reshape(-1)
    info = dict(meta or {})
    if clip_quantile is not None:
        info["clip_quantile"] = float(clip_quantile)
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
    return RipenessClassifier(kind, feature_set, classes, mean, scale, params, info, white_balance=white_balance, clip=clip)


def clip_bounds(Z: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature clip bounds (float32 (D,), (D,)) of standardised training crops Z (N, D): their
    ``q`` and ``1 - q`` quantiles (numpy's linear interpolation; ``q = 0``: minimum and maximum)."""
    Z = np.asarray(Z, np.float64)
    if q == 0:
        return Z.min(axis=0).astype(np.float32), Z.max(axis=0).astype(np.float32)
    lo, hi = np.quantile(Z, (q, 1.0 - q), axis=0)
    return lo.astype(np.float32), hi.astype(np.float32)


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


STRENGTHS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
"""The calibration strengths that :func:`choose_strength` tries (up to 3000 since 2026-12-16: on the
eight LED photos with the ``leaf`` white balance the best strength of one fold was the old edge, 100)."""


def _calibration_target(base: RipenessClassifier, X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int], bool]:
    """The crops a calibration fits (rotten ones left out when ``base``'s gate keeps them), the
    classes of the calibrated model's main part, and whether the gate is kept."""
    rot = LABELS.index("rotten")
    known = set(base.classes.tolist()) | ({rot} if base.gate is not None else set())
    unknown = sorted({LABELS[c] for c in y.tolist()} - {LABELS[c] for c in known})
    if unknown:
        raise InputError(f"calibration crops hold classes the model does not know: {', '.join(unknown)}")
    if y.size == 0:
        raise InputError("no calibration crops")
    present = sorted(set(y.tolist()))
    keep_gate = base.gate is not None and rot in present
    if keep_gate:  # rotten crops speak to the gate, which stays as it is
        sel = y != rot
        X, y = X[sel], y[sel]
        present = [c for c in present if c != rot]
    if len(present) < 2:
        raise InputError(f"calibration needs crops of at least two classes (besides rotten); got {[LABELS[c] for c in present]}")
    return X, y, present, keep_gate


def _fit_calibration(Z: np.ndarray, yi: np.ndarray, W0: np.ndarray, b0: np.ndarray, strength: float,
                     start: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients minimising the class-balanced cross-entropy on standardised crops Z (labels yi
    into the rows of W0) plus ``strength / 2 * (|W - W0|^2 + |b - b0|^2)``, searched from ``start``
    (default the base coefficients; the optimum does not depend on it, only the time it takes)."""
    from scipy.optimize import minimize

    w = balanced_weights(yi)  # sums to the number of crops: more crops, more trust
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

    W_start, b_start = (W0, b0) if start is None else start
    with threadpool_limits(1):  # tiny matrices: BLAS threads only cost (4x slower on a busy 2-core machine)
        res = minimize(loss, np.concatenate([W_start.reshape(-1), b_start]), jac=True, method="L-BFGS-B",
                       options={"maxiter": 500})
    return res.x[: c * d].reshape(c, d), res.x[c * d :]


def _prepared(base: RipenessClassifier, X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[int], bool]:
    X = np.asarray(X, np.float64).reshape(-1, base.scaler_mean.size)
    y = np.asarray(y, np.int64).reshape(-1)
    X, y, present, keep_gate = _calibration_target(base, X, y)
    Z = base.standardise(X)
    rows = [base.classes.tolist().index(c) for c in present]
    return Z, np.searchsorted(np.asarray(present), y), base.params["coef"].astype(np.float64)[rows], \
        base.params["intercept"].astype(np.float64)[rows], present, keep_gate


def cross_validate(base: RipenessClassifier, X: np.ndarray, y: np.ndarray, groups: np.ndarray,
                   strengths: tuple[float, ...] = STRENGTHS) -> dict[float, np.ndarray]:
    """Leave-one-group-out (one photo at a time) predictions of the calibration at each strength:
    ``{strength: labels (N,) into LABELS}`` for the crops the calibration fits (rotten ones left
    out when the base model's gate keeps them, as :func:`calibrate` does), every crop predicted by a
    model that did not see its photo.  With a single photo, every crop is its own group."""
    X = np.asarray(X, np.float64).reshape(-1, base.scaler_mean.size)
    y = np.asarray(y, np.int64).reshape(-1)
    groups = np.asarray(groups)
    if base.gate is not None and (y == LABELS.index("rotten")).any():
        sel = y != LABELS.index("rotten")
        X, y, groups = X[sel], y[sel], groups[sel]
    Z, yi, W0, b0, present, _ = _prepared(base, X, y)
    uniq = np.unique(groups)
    if uniq.size < 2:
        groups, uniq = np.arange(y.size), np.arange(y.size)
    out: dict[float, np.ndarray] = {}
    last: dict = {}  # each fold's solution at the previous (larger) strength: the start of the next search
    for st in sorted(strengths, reverse=True):
        pred = np.zeros(y.size, np.int64)
        for g in uniq:
            test = groups == g
            train = ~test
            if np.unique(yi[train]).size < 2:  # the other photos lack a class: it stays as the base model had it
                W, b = W0, b0
            else:
                W, b = _fit_calibration(Z[train], yi[train], W0, b0, st, last.get(g))
            last[g] = (W, b)
            pred[test] = np.asarray(present)[np.argmax(Z[test] @ W.T + b, axis=1)]
        out[float(st)] = pred
    return {st: out[float(st)] for st in strengths}


def choose_strength(base: RipenessClassifier, X: np.ndarray, y: np.ndarray, groups: np.ndarray,
                    strengths: tuple[float, ...] = STRENGTHS, within_one_crop: bool = True) -> tuple[float, dict[float, float]]:
    """The largest strength of :data:`STRENGTHS` (the one nearest the base model) whose leave-one-photo-out
    class-balanced accuracy (:func:`cross_validate`) is the best, or (``within_one_crop``, the default since
    2026-12-21) falls short of the best by at most one crop of the largest class (``1 / (C * n_max)``, the
    smallest step the score can take): on a few photos a smaller strength that wins by a single crop is no
    evidence that the crops should be trusted more.  Returns it and every strength's score."""
    preds = cross_validate(base, X, y, groups, strengths)
    y = np.asarray(y, np.int64).reshape(-1)
    if base.gate is not None:
        y = y[y != LABELS.index("rotten")]
    present = np.unique(y)
    scores = {st: round(float(np.mean([(p[y == c] == c).mean() for c in present])), 6) for st, p in preds.items()}
    best = max(scores.values())
    tol = 1.0 / (present.size * max(int((y == c).sum()) for c in present)) if within_one_crop else 0.0
    return max(st for st, v in scores.items() if v >= best - tol - 1e-6), scores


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
    towards the base model's: ``strength / 2 * (|W - W0|^2 + |b - b0|^2)``; a small ``strength``
    trusts the crops more (:func:`choose_strength` picks one by cross-validation).  The base
    model's standardiser and white balance are kept.  The calibrated model knows the classes of the
    crops only: a red/green data set (red -> ripe, green -> unripe) gives a ripe/unripe model (no
    half_ripe, no rotten), whose two rows start from the base model's rows of those classes.  A
    two-stage model's rotten gate is kept as it is when the crops hold rotten fruit, and dropped
    when they hold none.
    """
    if base.kind != "lr":
        raise InputError(f"calibration adapts an LR model; {base.name} is {base.kind}")
    if not strength > 0:
        raise InputError(f"the calibration strength must be positive, got {strength}")
    y_all = np.asarray(y, np.int64).reshape(-1)
    Z, yi, W0, b0, present, keep_gate = _prepared(base, X, y_all)
    W, b = _fit_calibration(Z, yi, W0, b0, strength)
    info = dict(base.meta)
    info["calibration"] = {**dict(meta or {}), "crops": int(y_all.size), "strength": float(strength),
                           "counts": {LABELS[k]: int((y_all == k).sum()) for k in np.unique(y_all)},
                           "classes": [LABELS[c] for c in present] + (["rotten"] if keep_gate else []),
                           "base_trained_utc": base.meta.get("trained_utc"),
                           "calibrated_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}
    params = {"coef": W.astype(np.float32), "intercept": b.astype(np.float32)}
    return dataclasses.replace(base, classes=np.asarray(present, np.int64), params=params, meta=info, path=None,
                               gate=base.gate if keep_gate else None)
