"""The ripeness classifier: LR, SVM or kNN on crop features, inference in numpy.

A model file is a ``.npz`` of plain arrays (``numpy.load(..., allow_pickle=False)``; no pickled
objects), written by :meth:`RipenessClassifier.save`:

=================  ==========================================================================
``p2ag_format``    ``"p2ag-ripeness-v1"``, ``"p2ag-ripeness-v2"`` when the model white-balances, or
                   ``"p2ag-ripeness-v3"`` when it also clips its standardised features (anything
                   else is not a model)
``white_balance``  v2 and v3: the per-image white balance applied before the features, one of
                   :data:`p2ag.colour.WHITE_BALANCES` (a v1 file means ``"none"``)
``clip_low``       v3 only: float32 (D,) and (D,), bounds on the standardised features: ``z =
``clip_high``      clip((x - mean) / scale, clip_low, clip_high)`` (the spread of the training
                   crops; a crop far outside it, e.g. under a light the model never saw, cannot
                   push the model further than the training crops did).  v1 and v2 files clip
                   nothing
``kind``           ``"lr"``, ``"svm"`` or ``"knn"``
``feature_set``    one of :data:`p2ag.classification.features.FEATURE_SETS` (``"raw16"``, ``"colour"``,
                   ``"colour_texture"``, ``"colour_foliage_texture"``,
                   ``"colour_foliage_core_texture"``, ...; see features.py)
``classes``        int (C,): indices into :data:`p2ag.LABELS` of the classes the model knows
``scaler_mean``    float32 (D,); features are standardised as ``(x - mean) / scale``
``scaler_scale``   float32 (D,)
``meta``           JSON text: training data, licences, counts, date
lr                 ``coef`` float32 (C, D), ``intercept`` float32 (C,); softmax of
                   ``z @ coef.T + intercept`` (a two-class model is stored as two rows)
svm                RBF SVC, one-vs-one: ``support_vectors`` float16 (S, D), ``dual_coef``
                   float32 (C-1, S), ``intercept`` (C(C-1)/2,), ``n_support`` (C,), ``gamma``,
                   ``prob_a``/``prob_b`` (Platt); probabilities by libsvm's pairwise coupling
knn                ``points`` float16 (M, D) (standardised), ``point_classes`` (M,) into
                   ``classes``, ``k``; probability = share of the k nearest (Euclidean)
=================  ==========================================================================

A two-stage model also holds a ``gate``: a two-class sound (stored as ``ripe``) / ``rotten``
model of the same kind and feature set, stored under the same names prefixed ``gate__``.  Then
``p(rotten) = gate``, and the main model (which does not know ``rotten``) shares out the rest:
``p(c) = (1 - p(rotten)) * main(c)``.  This lets data that speaks only of damage (tomato-ok-ng:
OK/NG) train the gate without teaching the main model that every sound fruit is ripe.

Probabilities are always (N, 4) in :data:`p2ag.LABELS` order (0 for classes the model does not
know); the label is the most probable class.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from p2ag import LABELS
from p2ag.classification.features import feature_dim, instance_features
from p2ag.colour import WHITE_BALANCES
from p2ag.errors import InputError
from p2ag.io.jsonfile import check_regular_file, loads_strict
from p2ag.models import MODELS_DIR
from p2ag.types import Instances

FORMAT = "p2ag-ripeness-v1"
FORMAT_V2 = "p2ag-ripeness-v2"  # v1 + ``white_balance``; written only when it is not "none"
FORMAT_V3 = "p2ag-ripeness-v3"  # v2 + ``clip_low`` / ``clip_high``; written only when the model clips
FORMATS = (FORMAT, FORMAT_V2, FORMAT_V3)
CLIP_KEYS = ("clip_low", "clip_high")
GATE_PREFIX = "gate__"
KINDS = ("lr", "svm", "knn")
DEFAULT_MODEL = MODELS_DIR / "ripeness_lr.npz"


def shipped_model_path(kind: str) -> Path:
    """Path of the shipped model of ``kind`` (``lr``, ``svm`` or ``knn``) in models/."""
    return MODELS_DIR / f"ripeness_{kind}.npz"


_REQUIRED = {
    "lr": ("coef", "intercept"),
    "svm": ("support_vectors", "dual_coef", "intercept", "n_support", "gamma", "prob_a", "prob_b"),
    "knn": ("points", "point_classes", "k"),
}
_COMMON = ("p2ag_format", "kind", "feature_set", "classes", "scaler_mean", "scaler_scale")
KNOWN_ARRAYS = frozenset(_COMMON + ("meta", "white_balance") + CLIP_KEYS + sum(_REQUIRED.values(), ())) | frozenset(
    GATE_PREFIX + k for k in _COMMON[1:] + CLIP_KEYS + sum(_REQUIRED.values(), ()))
"""Every array name a model file may hold; a file with any other is refused unread."""
MAX_ARRAY_BYTES = 64 << 20  # one array of a model file: far above the shipped ones (< 2 MB)


def check_npz_members(path: Path) -> None:
    """Refuse a model file with unknown or oversized arrays, reading only the zip directory and
    each array's .npy header (no array is loaded)."""
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                if name not in KNOWN_ARRAYS:
                    raise InputError(f"not a p2ag ripeness model: unexpected array {name[:60]!r} (not loaded)", path)
                with zf.open(info) as f:
                    version = np.lib.format.read_magic(f)
                    read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                    shape, _, dtype = read_header(f)  # the header only
                nbytes = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
                if dtype.hasobject or nbytes > MAX_ARRAY_BYTES:
                    raise InputError(f"corrupt ripeness model: array {name!r} is {dtype} {shape} "
                                     f"({'objects' if dtype.hasobject else f'{nbytes} bytes'}; refused unread)", path)
    except InputError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError, TypeError, RuntimeError) as exc:
        raise InputError(f"not a p2ag ripeness model (cannot be read as .npz: {type(exc).__name__})", path) from None


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def _sigmoid_predict(f: np.ndarray, a: float, b: float) -> np.ndarray:
    """libsvm's Platt sigmoid 1 / (1 + exp(f a + b)), computed stably."""
    t = f * a + b
    out = np.empty_like(t)
    pos = t >= 0
    out[pos] = np.exp(-t[pos]) / (1.0 + np.exp(-t[pos]))
    out[~pos] = 1.0 / (1.0 + np.exp(t[~pos]))
    return out


def _couple(r: np.ndarray) -> np.ndarray:
    """libsvm's multiclass_probability (Wu, Lin and Weng 2004, method 2) for one sample."""
    k = r.shape[0]
    Q = -r.T * r
    np.fill_diagonal(Q, 0.0)
    np.fill_diagonal(Q, (r.T**2).sum(axis=1) - np.diag(r) ** 2)
    p = np.full(k, 1.0 / k)
    eps = 0.005 / k
    for _ in range(max(100, k)):
        Qp = Q @ p
        pQp = float(p @ Qp)
        if np.max(np.abs(Qp - pQp)) < eps:
            break
        for t in range(k):
            diff = (-Qp[t] + pQp) / Q[t, t]
            p[t] += diff
            pQp = (pQp + diff * (diff * Q[t, t] + 2 * Qp[t])) / (1 + diff) / (1 + diff)
            Qp = (Qp + diff * Q[t, :]) / (1 + diff)
            p /= 1 + diff
    return p


@dataclass
class RipenessClassifier:
    """A trained ripeness model (see the module docs for the file format).

    Use :meth:`load` to read one (``None``: the shipped default LR model) and :meth:`predict` to
    label the instances of an image.
    """

    kind: str
    feature_set: str
    classes: np.ndarray  # int (C,) indices into LABELS
    scaler_mean: np.ndarray
    scaler_scale: np.ndarray
    params: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    gate: "RipenessClassifier | None" = None  # rotten-vs-sound model of a two-stage classifier
    white_balance: str = "none"  # per-image white balance before the features (p2ag.colour.WHITE_BALANCES)
    clip: tuple[np.ndarray, np.ndarray] | None = None  # (low, high) bounds on the standardised features (format v3)

    def __post_init__(self) -> None:
        self.check()
        if self.white_balance not in WHITE_BALANCES:
            raise InputError(f"corrupt ripeness model: unknown white balance {self.white_balance!r} "
                             f"(known: {', '.join(WHITE_BALANCES)})", self.path)
        if self.gate is not None:
            rot = LABELS.index("rotten")
            if self.gate.gate is not None or sorted(self.gate.classes.tolist()) != [0, rot] or rot in self.classes.tolist():
                raise InputError("corrupt ripeness model: a gate must be a two-class sound/rotten model and the main "
                                 "model must not know 'rotten'", self.path)
            if self.gate.feature_set != self.feature_set:
                raise InputError("corrupt ripeness model: gate and main model use different feature sets", self.path)

    # ------------------------------------------------------------------ checks
    def check(self, source: str | Path | None = None) -> None:
        """Validate shapes and values; faults are InputErrors naming ``source``."""
        src = source if source is not None else self.path

        def bad(msg: str) -> InputError:
            return InputError(f"corrupt ripeness model: {msg}", src)

        if self.kind not in KINDS:
            raise bad(f"unknown kind {self.kind!r} (known: {', '.join(KINDS)})")
        try:
            d = feature_dim(self.feature_set)
        except ValueError:
            raise bad(f"unknown feature set {self.feature_set!r}") from None
        if np.asarray(self.classes).dtype.kind not in "iu":
            raise bad("classes must be integer indices")
        self.classes = np.asarray(self.classes, dtype=np.int64).reshape(-1)
        c = self.classes.size
        if c < 2 or len(set(self.classes.tolist())) != c or self.classes.min() < 0 or self.classes.max() >= len(LABELS):
            raise bad(f"classes must be 2..{len(LABELS)} distinct indices into {LABELS}")
        self.scaler_mean = np.asarray(self.scaler_mean, np.float32).reshape(-1)
        self.scaler_scale = np.asarray(self.scaler_scale, np.float32).reshape(-1)
        if self.scaler_mean.shape != (d,) or self.scaler_scale.shape != (d,):
            raise bad(f"scaler must have {d} numbers for feature set {self.feature_set}")
        if not (np.all(np.isfinite(self.scaler_mean)) and np.all(np.isfinite(self.scaler_scale))):
            raise bad("scaler holds non-finite values")
        if not np.all(self.scaler_scale > 0):
            raise bad("scaler scale must be positive")
        if self.clip is not None:
            lo, hi = (np.asarray(v, np.float32).reshape(-1) for v in self.clip)
            if lo.shape != (d,) or hi.shape != (d,):
                raise bad(f"clip bounds must have {d} numbers each for feature set {self.feature_set}")
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
                raise bad("clip bounds must be finite with clip_low <= clip_high")
            self.clip = (lo, hi)
        missing = [k for k in _REQUIRED[self.kind] if k not in self.params]
        if missing:
            raise bad(f"{self.kind} model lacks {', '.join(missing)}")
        p = self.params
        for key, arr in p.items():
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                raise bad(f"'{key}' holds non-finite values")
        if self.kind == "lr":
            if p["coef"].shape != (c, d) or p["intercept"].shape != (c,):
                raise bad(f"lr coef must be ({c}, {d}) and intercept ({c},)")
        elif self.kind == "svm":
            ns = p["n_support"].astype(np.int64)
            s = int(ns.sum()) if ns.size else 0
            if ns.shape != (c,) or p["support_vectors"].shape != (s, d) or p["dual_coef"].shape != (c - 1, s):
                raise bad("svm support vectors / dual coefficients do not match n_support")
            npair = c * (c - 1) // 2
            if p["intercept"].shape != (npair,) or p["prob_a"].shape != (npair,) or p["prob_b"].shape != (npair,):
                raise bad(f"svm needs {npair} intercepts and Platt parameters")
            if not float(p["gamma"]) > 0:
                raise bad("svm gamma must be positive")
        else:
            m = p["points"].shape[0] if p["points"].ndim == 2 else -1
            if p["points"].shape != (m, d) or m < 1 or p["point_classes"].shape != (m,):
                raise bad(f"knn points must be (M, {d}) with M point classes")
            if p["point_classes"].min() < 0 or p["point_classes"].max() >= c:
                raise bad("knn point classes out of range")
            if not 1 <= int(p["k"]) <= m:
                raise bad("knn k must be between 1 and the number of points")

    # ------------------------------------------------------------------ identity
    @property
    def name(self) -> str:
        """Short name for reports, e.g. ``lr-raw16`` (``-2stage`` when a rotten gate is present,
        ``-METHOD`` when the model white-balances, e.g. ``lr-colour_texture-grey_world``)."""
        return (f"{self.kind}-{self.feature_set}" + ("-2stage" if self.gate is not None else "")
                + ("" if self.white_balance == "none" else f"-{self.white_balance}"))

    @property
    def labels(self) -> tuple[str, ...]:
        known = set(self.classes.tolist()) | (set(self.gate.classes.tolist()) if self.gate is not None else set())
        return tuple(LABELS[i] for i in sorted(known))

    # ------------------------------------------------------------------ inference
    def standardise(self, X: np.ndarray) -> np.ndarray:
        """The standardised features (N, D) float64 the model reads: ``(x - mean) / scale``, clipped to
        the model's bounds when it has them (format v3)."""
        X = np.asarray(X, np.float64).reshape(-1, self.scaler_mean.size)
        Z = (X - self.scaler_mean.astype(np.float64)) / self.scaler_scale.astype(np.float64)
        if self.clip is not None:
            np.clip(Z, self.clip[0].astype(np.float64), self.clip[1].astype(np.float64), out=Z)
        return Z

    def predict_proba_features(self, X: np.ndarray) -> np.ndarray:
        """Probabilities (N, 4) in LABELS order for feature vectors X (N, D)."""
        X = np.asarray(X, np.float64).reshape(-1, self.scaler_mean.size)
        n = X.shape[0]
        out = np.zeros((n, len(LABELS)), np.float64)
        if n == 0:
            return out
        Z = self.standardise(X)
        p = self.params
        if self.kind == "lr":
            P = _softmax(Z @ p["coef"].astype(np.float64).T + p["intercept"].astype(np.float64))
        elif self.kind == "knn":
            pts = p["points"].astype(np.float64)
            d2 = (Z**2).sum(1)[:, None] - 2.0 * Z @ pts.T + (pts**2).sum(1)[None, :]
            k = int(p["k"])
            # stable order: nearest first, ties by training index (as a stable sort would)
            nn = np.argsort(d2, axis=1, kind="stable")[:, :k]
            votes = p["point_classes"].astype(np.int64)[nn]
            P = np.stack([(votes == j).sum(1) for j in range(self.classes.size)], axis=1) / k
        else:
            P = self._svm_proba(Z)
        out[:, self.classes] = P
        if self.gate is not None:
            rot = LABELS.index("rotten")
            p_rot = self.gate.predict_proba_features(X)[:, rot]
            out *= (1.0 - p_rot)[:, None]
            out[:, rot] = p_rot
        return out

    def _svm_proba(self, Z: np.ndarray) -> np.ndarray:
        p = self.params
        sv = p["support_vectors"].astype(np.float64)
        gamma = float(p["gamma"])
        K = np.exp(-gamma * np.maximum((Z**2).sum(1)[:, None] - 2.0 * Z @ sv.T + (sv**2).sum(1)[None, :], 0.0))
        dual = p["dual_coef"].astype(np.float64)
        ns = p["n_support"].astype(np.int64)
        start = np.concatenate([[0], np.cumsum(ns)])
        c = ns.size
        n = Z.shape[0]
        dec = np.zeros((n, c * (c - 1) // 2))
        q = 0
        for i in range(c):
            for j in range(i + 1, c):
                si, sj = slice(start[i], start[i + 1]), slice(start[j], start[j + 1])
                dec[:, q] = K[:, si] @ dual[j - 1, si] + K[:, sj] @ dual[i, sj] + float(p["intercept"][q])
                q += 1
        pa, pb = p["prob_a"].astype(np.float64), p["prob_b"].astype(np.float64)
        P = np.zeros((n, c))
        min_prob = 1e-7
        for s in range(n):
            r = np.zeros((c, c))
            q = 0
            for i in range(c):
                for j in range(i + 1, c):
                    v = float(_sigmoid_predict(np.array([dec[s, q]]), pa[q], pb[q])[0])
                    v = min(max(v, min_prob), 1 - min_prob)
                    r[i, j], r[j, i] = v, 1 - v
                    q += 1
            P[s] = _couple(r)
        return P

    def features(self, rgb: np.ndarray, instances: Instances) -> np.ndarray:
        """This model's feature vectors (N, D) for the instances of one image."""
        return instance_features(rgb, instances, self.feature_set, self.white_balance)

    def predict_proba(self, rgb: np.ndarray, instances: Instances) -> np.ndarray:
        return self.predict_proba_features(self.features(rgb, instances))

    def predict(self, rgb: np.ndarray, instances: Instances) -> tuple[list[str], np.ndarray]:
        """Labels (list of N names from LABELS) and probabilities (N, 4) in LABELS order."""
        probs = self.predict_proba(rgb, instances)
        return self.labels_of(probs), probs

    @staticmethod
    def labels_of(probs: np.ndarray) -> list[str]:
        return [LABELS[int(i)] for i in np.argmax(probs, axis=1)] if len(probs) else []

    # ------------------------------------------------------------------ files
    def to_arrays(self) -> dict[str, np.ndarray]:
        fmt = FORMAT_V3 if self.clip is not None or (self.gate is not None and self.gate.clip is not None) else (
            FORMAT if self.white_balance == "none" else FORMAT_V2)
        arrays: dict[str, np.ndarray] = {
            "p2ag_format": np.array(fmt),
            "kind": np.array(self.kind),
            "feature_set": np.array(self.feature_set),
            "classes": self.classes.astype(np.int64),
            "scaler_mean": self.scaler_mean,
            "scaler_scale": self.scaler_scale,
            "meta": np.array(json.dumps(self.meta, sort_keys=True)),
        }
        if self.white_balance != "none" or fmt == FORMAT_V3:
            arrays["white_balance"] = np.array(self.white_balance)
        if self.clip is not None:
            arrays["clip_low"], arrays["clip_high"] = self.clip
        for k, v in self.params.items():
            arrays[k] = np.asarray(v)
        if self.gate is not None:
            for k, v in self.gate.to_arrays().items():
                if k not in ("p2ag_format", "meta", "white_balance"):
                    arrays[GATE_PREFIX + k] = v
        return arrays

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.to_arrays())
        return buf.getvalue()

    def save(self, path: str | Path) -> int:
        """Write the model atomically; returns its size in bytes."""
        from p2ag.io.atomic import atomic_path

        path = Path(path)
        if path.suffix != ".npz":
            raise InputError("a ripeness model file must end in .npz", path)
        data = self.to_bytes()
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
        return len(data)

    @classmethod
    def load(cls, path: str | Path | None = None) -> "RipenessClassifier":
        """Read a model file (``None``: the shipped default, src/p2ag/models/ripeness_lr.npz)."""
        path = DEFAULT_MODEL if path is None else Path(path)
        hint = " (the shipped default; train one with `p2ag train classifier`)" if path == DEFAULT_MODEL else ""
        check_regular_file(path, f"ripeness model file not found{hint}", "ripeness model")
        check_npz_members(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
            raise InputError(f"not a p2ag ripeness model (cannot be read as .npz: {type(exc).__name__})", path) from None
        if not isinstance(arrays, dict) or "p2ag_format" not in arrays:
            raise InputError("not a p2ag ripeness model (no 'p2ag_format' entry)", path)
        fmt = str(arrays["p2ag_format"])
        if fmt not in FORMATS:
            raise InputError(f"not a p2ag ripeness model (format {fmt!r}, expected {' or '.join(map(repr, FORMATS))})", path)
        if (fmt != FORMAT) != ("white_balance" in arrays):
            raise InputError(f"corrupt ripeness model: format {fmt!r} " + ("has no" if fmt == FORMAT else "needs") +
                             " 'white_balance' entry", path)
        clipped = [k for k in arrays if k.removeprefix(GATE_PREFIX) in CLIP_KEYS]
        if clipped and fmt != FORMAT_V3:
            raise InputError(f"corrupt ripeness model: format {fmt!r} has no clip bounds, but the file holds "
                             f"{', '.join(sorted(clipped))}", path)
        wb = str(arrays.pop("white_balance", "none"))
        try:
            meta = loads_strict(str(arrays.get("meta", "{}")))
        except InputError:
            raise InputError("corrupt ripeness model: 'meta' is not JSON", path) from None
        gate_arrays = {k[len(GATE_PREFIX):]: v for k, v in arrays.items() if k.startswith(GATE_PREFIX)}
        main_arrays = {k: v for k, v in arrays.items() if not k.startswith(GATE_PREFIX)}
        gate = cls._from_arrays(gate_arrays, path, {}, None) if gate_arrays else None
        return cls._from_arrays(main_arrays, path, meta if isinstance(meta, dict) else {}, gate, wb)

    @classmethod
    def _from_arrays(cls, arrays: dict[str, np.ndarray], path: Path, meta: dict, gate: "RipenessClassifier | None",
                     white_balance: str = "none") -> "RipenessClassifier":
        for key in ("kind", "feature_set", "classes", "scaler_mean", "scaler_scale"):
            if key not in arrays:
                raise InputError(f"corrupt ripeness model: no '{key}' entry", path)
        if (CLIP_KEYS[0] in arrays) != (CLIP_KEYS[1] in arrays):
            raise InputError("corrupt ripeness model: clip_low and clip_high come together", path)
        clip = (arrays[CLIP_KEYS[0]], arrays[CLIP_KEYS[1]]) if CLIP_KEYS[0] in arrays else None
        skip = {"p2ag_format", "kind", "feature_set", "classes", "scaler_mean", "scaler_scale", "meta", *CLIP_KEYS}
        params = {k: v for k, v in arrays.items() if k not in skip}
        for k, v in params.items():
            if v.dtype.kind not in "fiu":
                raise InputError(f"corrupt ripeness model: '{k}' is not numeric", path)
        try:
            if clip is not None and any(v.dtype.kind != "f" for v in clip):
                raise InputError("corrupt ripeness model: clip bounds are not floating point", path)
            return cls(str(arrays["kind"]), str(arrays["feature_set"]), arrays["classes"], arrays["scaler_mean"],
                       arrays["scaler_scale"], params, meta, path, gate, white_balance, clip)
        except InputError as exc:
            raise InputError(exc.fault, path) from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"corrupt ripeness model: {exc}", path) from None
