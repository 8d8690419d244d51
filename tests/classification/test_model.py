"""Model files and numpy inference: round trip, agreement with scikit-learn, bad files."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from p2ag import LABELS
from p2ag.classification import RipenessClassifier
from p2ag.classification.features import feature_dim
from p2ag.classification.train import fit_model
from p2ag.errors import InputError
from p2ag.types import Instances

FS = "colour"


def _data(n_per: int = 40, classes: tuple[int, ...] = (0, 1, 2, 3), seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = feature_dim(FS)
    centres = rng.normal(0, 1.0, (len(LABELS), d))
    X = np.concatenate([centres[c] + rng.normal(0, 1.5, (n_per, d)) for c in classes]).astype(np.float32)
    y = np.repeat(np.array(classes), n_per)
    return X, y


def _image_and_instances() -> tuple[np.ndarray, Instances]:
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    masks = np.zeros((3, 40, 50), bool)
    masks[0, 5:15, 5:20] = True
    masks[1, 20:35, 30:45] = True  # masks[2] stays empty
    boxes = np.array([[5, 5, 20, 15], [30, 20, 45, 35], [0, 0, 0, 0]], np.float32)
    return rgb, Instances(masks, boxes, np.ones(3))


@pytest.mark.parametrize("kind", ["lr", "svm", "knn"])
def test_save_load_round_trip_identical(tmp_path: Path, kind: str) -> None:
    X, y = _data()
    clf = fit_model(kind, X, y, FS, seed=0)
    rgb, inst = _image_and_instances()
    labels, probs = clf.predict(rgb, inst)
    path = tmp_path / f"m_{kind}.npz"
    nbytes = clf.save(path)
    assert nbytes == path.stat().st_size
    back = RipenessClassifier.load(path)
    labels2, probs2 = back.predict(rgb, inst)
    assert labels == labels2 and all(lab in LABELS for lab in labels)
    np.testing.assert_array_equal(probs, probs2)
    np.testing.assert_array_equal(clf.predict_proba_features(X), back.predict_proba_features(X))
    assert probs.shape == (3, 4)
    np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-9)
    assert back.name == f"{kind}-{FS}"


def test_lr_matches_sklearn() -> None:
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    X, y = _data()
    clf = fit_model("lr", X, y, FS, C=0.5)
    sc = StandardScaler().fit(X)
    ref = LogisticRegression(C=0.5, class_weight="balanced", max_iter=3000).fit(sc.transform(X), y)
    np.testing.assert_allclose(clf.predict_proba_features(X), ref.predict_proba(sc.transform(X)), atol=1e-4)


def test_svm_matches_sklearn_probabilities() -> None:
    from sklearn.svm import SVC

    X, y = _data()
    clf = fit_model("svm", X, y, FS, quantize=False, C=3.0, seed=0)
    Z = (X.astype(np.float64) - clf.scaler_mean) / clf.scaler_scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        ref = SVC(C=3.0, probability=True, class_weight="balanced", random_state=0).fit(Z, y)
        expected = ref.predict_proba(Z)
    np.testing.assert_allclose(clf.predict_proba_features(X), expected, atol=1e-3)


def test_knn_matches_sklearn() -> None:
    from sklearn.neighbors import KNeighborsClassifier

    X, y = _data(n_per=30)
    clf = fit_model("knn", X, y, FS, quantize=False, k=5, knn_per_class=1000)
    Z = (X.astype(np.float64) - clf.scaler_mean) / clf.scaler_scale
    ref = KNeighborsClassifier(5).fit(Z, y)
    Xq, _ = _data(n_per=5, seed=3)
    Zq = (Xq.astype(np.float64) - clf.scaler_mean) / clf.scaler_scale
    np.testing.assert_allclose(clf.predict_proba_features(Xq), ref.predict_proba(Zq), atol=1e-12)


def test_two_class_model_gives_four_probabilities() -> None:
    X, y = _data(classes=(0, 3))
    clf = fit_model("lr", X, y, FS)
    P = clf.predict_proba_features(X)
    assert P.shape == (len(X), 4)
    assert np.all(P[:, 1:3] == 0)
    assert (P.argmax(1) == y).mean() > 0.9


def test_empty_instances_and_empty_masks() -> None:
    X, y = _data()
    clf = fit_model("lr", X, y, FS)
    labels, probs = clf.predict(np.zeros((8, 9, 3), np.uint8), Instances.empty(8, 9))
    assert labels == [] and probs.shape == (0, 4)
    rgb = np.zeros((8, 9, 3), np.uint8)
    inst = Instances(np.zeros((2, 8, 9), bool), np.zeros((2, 4), np.float32), np.ones(2))
    labels, probs = clf.predict(rgb, inst)
    assert len(labels) == 2 and np.all(np.isfinite(probs))


# ----------------------------------------------------------------------------- bad files
def _bad_files(tmp_path: Path) -> list[Path]:
    text = tmp_path / "text.npz"
    text.write_text("hello, not a model\n")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.arange(3))
    X, y = _data()
    arrays = fit_model("lr", X, y, FS).to_arrays()
    arrays["coef"] = arrays["coef"][:, :5]
    broken = tmp_path / "broken.npz"
    np.savez(broken, **arrays)
    truncated = tmp_path / "truncated.npz"
    good = tmp_path / "good.npz"
    fit_model("lr", X, y, FS).save(good)
    truncated.write_bytes(good.read_bytes()[:200])
    return [text, foreign, broken, truncated, tmp_path / "missing.npz"]


def test_bad_model_files_raise_input_error(tmp_path: Path) -> None:
    for path in _bad_files(tmp_path):
        with pytest.raises(InputError) as exc:
            RipenessClassifier.load(path)
        msg = str(exc.value)
        assert path.name in msg and "\n" not in msg


def test_cli_bad_model_exit_2_one_line(tmp_path: Path) -> None:
    text, foreign = _bad_files(tmp_path)[:2]
    ann = tmp_path / "a.json"
    ann.write_text(json.dumps({"images": [{"id": 1, "file_name": "x.png", "width": 4, "height": 4}],
                               "categories": [{"id": 1, "name": "red"}],
                               "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 2, 2]}]}))
    import cv2

    cv2.imwrite(str(tmp_path / "x.png"), np.zeros((4, 4, 3), np.uint8))
    for bad in (text, foreign):
        out = tmp_path / "report.json"
        r = subprocess.run([sys.executable, "-m", "p2ag.cli", "eval", "classification", "--images", str(tmp_path),
                            "--annotations", str(ann), "--model", str(bad), "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and bad.name in lines[0] and "Traceback" not in r.stderr
        assert not out.exists()


def test_every_shipped_model_loads():
    from p2ag.classification.model import RipenessClassifier
    from p2ag.models import MODELS_DIR

    paths = sorted(MODELS_DIR.glob("ripeness_*.npz"))
    assert paths
    for p in paths:
        RipenessClassifier.load(p)  # raises on a file the loader's checks refuse


def test_the_simulated_camera_model_predicts_as_it_always_did() -> None:
    """ripeness_simcam_lr.npz (colour_texture, v1 file, no white balance) gives the probabilities it
    gave when it was trained (2026-12-16, on the ripening fruit of p2ag.sim.ripening; the file before
    was pinned with the code of c1edf3b): a guard on the feature code, not on the model's judgement of
    these flat, unshaded discs, which lie outside what it was trained on (it calls the flat red disc
    half-ripe and the flat green one ripe; on rendered fruit: docs/RESULTS.md "Classifier for the
    simulated camera")."""
    import cv2

    from p2ag.models import MODELS_DIR

    rng = np.random.default_rng(5)
    img = np.clip(np.full((120, 160, 3), (70, 110, 60), int) + rng.integers(-20, 20, (120, 160, 3)), 0, 255).astype(np.uint8)
    masks = np.zeros((4, 120, 160), bool)
    for i, c in enumerate([(200, 40, 30), (220, 140, 50), (90, 170, 60), (120, 90, 70)]):
        m = np.zeros((120, 160), np.uint8)
        cv2.circle(m, (25 + 36 * i, 60), 14, 1, -1)
        masks[i] = m > 0
        img[masks[i]] = c
    boxes = np.array([[11 + 36 * i, 46, 40 + 36 * i, 75] for i in range(4)], np.float32)
    clf = RipenessClassifier.load(MODELS_DIR / "ripeness_simcam_lr.npz")
    assert clf.name == "lr-colour_texture"
    p = clf.predict_proba(img, Instances(masks=masks, boxes=boxes, scores=np.ones(4, np.float32)))
    expected = [[0.26477, 0.735172, 5.7e-05, 0.0], [5.2e-05, 0.999947, 1e-06, 0.0], [1.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.999999, 1e-06]]
    assert np.allclose(p, expected, atol=2e-6)
