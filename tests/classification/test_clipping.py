"""Models that clip their standardised features (file format v3), and v1 / v2 files that still load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from p2ag.classification import RipenessClassifier
from p2ag.classification.features import feature_dim
from p2ag.classification.model import FORMAT_V2, FORMAT_V3
from p2ag.classification.train import calibrate, clip_bounds, fit_model
from p2ag.errors import InputError

D = feature_dim("colour")


def _data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 1, (90, D)).astype(np.float32)
    y = np.repeat([0, 1, 2], 30)
    X[:, 0] += 2.0 * (y == 0)  # feature 0 tells ripe from the rest
    return X, y


def test_clip_bounds_are_quantiles_or_extremes() -> None:
    Z = np.arange(101, dtype=np.float64)[:, None] * np.array([[1.0, -2.0]])
    lo, hi = clip_bounds(Z, 0.0)
    assert lo.tolist() == [0.0, -200.0] and hi.tolist() == [100.0, 0.0]
    lo, hi = clip_bounds(Z, 0.05)
    assert lo.tolist() == [5.0, -190.0] and hi.tolist() == [95.0, -10.0]


def test_fit_clips_training_and_inference() -> None:
    X, y = _data()
    clf = fit_model("lr", X, y, "colour", clip_quantile=0.0)
    Z = (X.astype(np.float64) - clf.scaler_mean) / clf.scaler_scale
    assert np.allclose(clf.clip[0], Z.min(0), atol=1e-5) and np.allclose(clf.clip[1], Z.max(0), atol=1e-5)
    assert clf.meta["clip_quantile"] == 0.0
    # a crop far outside the training spread reads as one at the bound
    far = X[:1].copy()
    far[0, 0] = 1e4
    at_bound = X[:1].astype(np.float64).copy()
    at_bound[0, 0] = clf.clip[1][0] * clf.scaler_scale[0] + clf.scaler_mean[0]
    assert np.allclose(clf.predict_proba_features(far), clf.predict_proba_features(at_bound), atol=1e-6)
    assert np.array_equal(clf.standardise(far)[0, 0], np.float64(clf.clip[1][0]))
    # without clipping the same crop goes further
    plain = fit_model("lr", X, y, "colour")
    assert plain.clip is None and plain.standardise(far)[0, 0] > 1000
    with pytest.raises(InputError):
        fit_model("lr", X, y, "colour", clip_quantile=0.5)


def test_v3_round_trip_and_calibration_keeps_the_bounds(tmp_path: Path) -> None:
    X, y = _data()
    clf = fit_model("lr", X, y, "colour", clip_quantile=0.01)
    path = tmp_path / "m.npz"
    clf.save(path)
    with np.load(path) as z:
        assert str(z["p2ag_format"]) == FORMAT_V3 and str(z["white_balance"]) == "none"
        assert np.array_equal(z["clip_low"], clf.clip[0]) and np.array_equal(z["clip_high"], clf.clip[1])
    back = RipenessClassifier.load(path)
    assert back.white_balance == "none" and np.array_equal(back.clip[0], clf.clip[0])
    far = X[:3] * 50
    assert np.allclose(back.predict_proba_features(far), clf.predict_proba_features(far))
    cal = calibrate(back, X[::3], y[::3], strength=1.0)
    assert all(np.array_equal(a, b) for a, b in zip(cal.clip, back.clip))


def test_v2_file_still_loads_and_clips_nothing(tmp_path: Path) -> None:
    X, y = _data()
    clf = fit_model("lr", X, y, "colour", white_balance="grey_world")
    path = tmp_path / "v2.npz"
    clf.save(path)
    with np.load(path) as z:
        assert str(z["p2ag_format"]) == FORMAT_V2 and "clip_low" not in z.files
    back = RipenessClassifier.load(path)
    assert back.clip is None
    far = X[:2] * 1e3
    assert np.allclose(back.standardise(far), (far - clf.scaler_mean) / clf.scaler_scale)


def test_bad_clip_entries_are_refused(tmp_path: Path) -> None:
    arrays = fit_model("lr", *_data(), "colour", clip_quantile=0.0).to_arrays()
    cases = {
        "v2 with bounds": dict(arrays, p2ag_format=np.array(FORMAT_V2)),
        "one bound": {k: v for k, v in arrays.items() if k != "clip_high"},
        "wrong length": dict(arrays, clip_low=arrays["clip_low"][:-1]),
        "low above high": dict(arrays, clip_low=arrays["clip_high"] + 1),
        "not finite": dict(arrays, clip_high=np.full(D, np.inf, np.float32)),
        "v3 without white balance": {k: v for k, v in arrays.items() if k != "white_balance"},
    }
    for name, bad in cases.items():
        p = tmp_path / f"{name.replace(' ', '_')}.npz"
        np.savez(p, **bad)
        with pytest.raises(InputError, match="corrupt ripeness model|not a p2ag"):
            RipenessClassifier.load(p)
