"""Training: balancing, the two-stage model, the train/eval commands, the shipped models."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from p2ag import LABELS
from p2ag.classification import DEFAULT_MODEL, RipenessClassifier, shipped_model_path
from p2ag.classification.features import feature_dim
from p2ag.classification.train import balanced_weights, fit_classifier
from p2ag.types import Instances

ROOT = Path(__file__).resolve().parents[2]


def test_balanced_weights() -> None:
    y = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 1])
    w = balanced_weights(y)
    assert w[y == 0].sum() == pytest.approx(w[y == 1].sum())
    assert w.sum() == pytest.approx(y.size)
    g = np.array([0, 0, 1, 0, 1, 1, 1, 1, 1, 1])  # class 0: sources 0 (2 crops) and 1 (1 crop)
    w = balanced_weights(y, g)
    assert w[(y == 0) & (g == 0)].sum() == pytest.approx(w[(y == 0) & (g == 1)].sum())
    assert w[y == 0].sum() == pytest.approx(w[y == 1].sum())


def test_two_stage_model(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    d = feature_dim("colour")
    centres = rng.normal(0, 1, (4, d))
    y = np.repeat([0, 1, 2, 0, 3], 30)
    damage = np.repeat([False, False, False, True, True], 30)
    X = (centres[y] + rng.normal(0, 1.0, (y.size, d))).astype(np.float32)
    clf = fit_classifier("lr", X, y, "colour", damage_only=damage, two_stage=True)
    assert clf.gate is not None and clf.name == "lr-colour-2stage"
    assert LABELS.index("rotten") not in clf.classes.tolist()
    P = clf.predict_proba_features(X)
    np.testing.assert_allclose(P.sum(1), 1.0, atol=1e-9)
    assert (P.argmax(1) == y).mean() > 0.9
    path = tmp_path / "two.npz"
    clf.save(path)
    back = RipenessClassifier.load(path)
    assert back.name == clf.name
    np.testing.assert_array_equal(back.predict_proba_features(X), P)
    flat = fit_classifier("lr", X, y, "colour", damage_only=damage, two_stage=False)
    assert flat.gate is None and LABELS.index("rotten") in flat.classes.tolist()


def _toy_dataset(root: Path, n_images: int = 10, seed: int = 0) -> Path:
    """Images of coloured discs on grey with COCO polygons: red = ripe, green = unripe, orange = half_ripe."""
    rng = np.random.default_rng(seed)
    (root / "img").mkdir(parents=True, exist_ok=True)
    colours = {"b_fully_ripened": (200, 30, 30), "b_half_ripened": (220, 140, 40), "b_green": (60, 170, 50)}
    cats = [{"id": i + 1, "name": n} for i, n in enumerate(colours)]
    images, anns = [], []
    for i in range(n_images):
        img = np.full((80, 120, 3), 110, np.uint8)
        for j, (name, col) in enumerate(colours.items()):
            cx, cy, r = 20 + 40 * j, 40, 12
            c = np.clip(np.array(col) + rng.integers(-20, 20, 3), 0, 255)
            cv2.circle(img, (cx, cy), r, tuple(int(v) for v in c), -1)
            poly = [float(v) for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)
                    for v in (cx + r * np.cos(a), cy + r * np.sin(a))]
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": j + 1, "segmentation": [poly],
                         "bbox": [cx - r, cy - r, 2 * r, 2 * r], "iscrowd": 0})
        name = f"toy_{seed}_{i}.png"
        cv2.imwrite(str(root / "img" / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        images.append({"id": i + 1, "file_name": name, "width": 120, "height": 80})
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}))
    return path


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "p2ag.cli", *args], capture_output=True, text=True, timeout=180)


def test_train_and_eval_commands(tmp_path: Path) -> None:
    ann = _toy_dataset(tmp_path / "toy")
    model = tmp_path / "m.npz"
    r = _cli("train", "classifier", "--data", f"{ann}:{tmp_path / 'toy' / 'img'}", "--split", "all", "--model", "lr",
             "--features", "colour", "--out", str(model))
    assert r.returncode == 0, r.stderr
    clf = RipenessClassifier.load(model)
    assert clf.name == "lr-colour" and set(clf.labels) == {"ripe", "half_ripe", "unripe"}
    ann2 = _toy_dataset(tmp_path / "toy2", n_images=4, seed=1)
    out = tmp_path / "rep.json"
    r = _cli("eval", "classification", "--images", str(tmp_path / "toy2" / "img"), "--annotations", str(ann2),
             "--model", str(model), "--out", str(out))
    assert r.returncode == 0, r.stderr
    rep = json.loads(out.read_text())
    assert rep["crops"] == 12
    m = rep["models"]["lr-colour"]
    for key in ("accuracy", "macro_f1", "per_class", "confusion", "labels", "model_bytes", "us_per_crop"):
        assert key in m
    assert m["labels"] == list(LABELS) and np.array(m["confusion"]).sum() == 12
    assert m["accuracy"] == 1.0  # well-separated colours


def test_unmapped_class_is_exit_2(tmp_path: Path) -> None:
    ann = _toy_dataset(tmp_path / "toy", n_images=1)
    data = json.loads(ann.read_text())
    data["categories"][0]["name"] = "purple"
    ann.write_text(json.dumps(data))
    r = _cli("train", "classifier", "--data", f"{ann}:{tmp_path / 'toy' / 'img'}", "--out", str(tmp_path / "m.npz"))
    assert r.returncode == 2 and "purple" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize("kind", ["lr", "svm", "knn"])
def test_shipped_models(kind: str) -> None:
    path = shipped_model_path(kind)
    clf = RipenessClassifier.load(path)
    assert clf.kind == kind
    if kind == "lr":
        assert path == DEFAULT_MODEL and path.stat().st_size <= 100_000
        assert RipenessClassifier.load(None).name == clf.name
    rgb = np.zeros((60, 60, 3), np.uint8)
    rgb[...] = (90, 120, 80)
    masks = np.zeros((3, 60, 60), bool)
    cv2.circle(rgb, (20, 20), 12, (210, 25, 20), -1)
    masks[0] = cv2.circle(np.zeros((60, 60), np.uint8), (20, 20), 12, 1, -1).astype(bool)
    cv2.circle(rgb, (42, 42), 12, (70, 160, 40), -1)
    masks[1] = cv2.circle(np.zeros((60, 60), np.uint8), (42, 42), 12, 1, -1).astype(bool)
    inst = Instances(masks, np.array([[8, 8, 33, 33], [30, 30, 55, 55], [0, 0, 0, 0]], np.float32), np.ones(3))
    labels, probs = clf.predict(rgb, inst)
    assert probs.shape == (3, 4) and len(labels) == 3
    if kind == "lr":  # a red disc and a green disc
        assert labels[0] == "ripe" and labels[1] == "unripe"


def test_okng_split_keeps_copies_together() -> None:
    from p2ag.io.splits import okng_split

    names = [f"IMG_{n}.jpg" for n in range(8000, 8200)]
    sides = [okng_split(n) for n in names]
    assert 0.1 < sides.count("val") / len(sides) < 0.3  # about a fifth
    for n in names:
        assert okng_split(n.replace(".jpg", "_1.jpg")) == okng_split(n)


DATA = ROOT.parent / "shared" / "data"


@pytest.mark.slow
@pytest.mark.needs_data
def test_shipped_lr_on_real_validation(tmp_path: Path) -> None:
    """The shipped default on the held-out Laboro photos and OK/NG photos (docs/RESULTS.md)."""
    lab = DATA / "laboro-tomato" / "train"
    okng = DATA / "tomato-ok-ng" / "train"
    if not (lab / "annotations.json").is_file() or not (okng / "annotations.json").is_file():
        pytest.skip(f"real data not found under {DATA}")
    out = tmp_path / "lab.json"
    r = _cli("eval", "classification", "--images", str(lab / "images"), "--annotations", str(lab / "annotations.json"),
             "--split", "val", "--model", "lr", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rep = json.loads(out.read_text())
    # measured 0.886 with the grey-world white balance (0.899 without; models/ripeness_MODEL_CARD.md)
    assert rep["crops"] > 300 and rep["models"]["lr"]["accuracy"] >= 0.87
    r = _cli("eval", "classification", "--images", str(lab / "images"), "--annotations", str(lab / "annotations.json"),
             "--split", "val", "--model", "lr", "--illuminant", "led_purple", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["models"]["lr"]["accuracy"] >= 0.85  # measured 0.879 (0.175 before the white balance)
    out = tmp_path / "ok.json"
    r = _cli("eval", "classification", "--images", str(okng / "images"), "--annotations", str(okng / "annotations.json"),
             "--ok-ng", "--split", "val", "--model", "lr", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["models"]["lr"]["rotten_vs_sound"]["accuracy"] >= 0.9


@pytest.mark.slow
@pytest.mark.needs_data
def test_shipped_lr_under_purple_led_light() -> None:
    """The shipped default on the eight purple-LED photos (tuning data, docs/RESULTS.md "Ripeness under LED grow
    light"): with its foliage-gated white balance most green fruit stay green, and a calibration on seven photos
    carries over to the eighth (leave-one-photo-out)."""
    from p2ag.classification.data import Source, load_crops
    from p2ag.classification.train import calibrate, choose_strength

    calib = DATA / "tomato-plant-factory-calib"
    if not (calib / "annotations.json").is_file():
        pytest.skip(f"LED photos not found under {DATA}")
    clf = RipenessClassifier.load(None)
    assert clf.white_balance == "shades_of_grey_leaf" and clf.feature_set == "colour_foliage_core_texture"
    cs = load_crops(Source(calib / "annotations.json", calib / "images"), [clf.feature_set], white_balance=clf.white_balance)
    X, y, photos = cs.features[clf.feature_set], cs.y, np.array(cs.groups)
    green, unripe = y == LABELS.index("unripe"), LABELS.index("unripe")
    pred = clf.predict_proba_features(X).argmax(1)
    assert (pred[green] != unripe).sum() <= 7 and np.mean(np.where(green, pred == unripe, pred != unripe)) >= 0.92  # measured 6, 0.928
    loo = np.zeros(y.size, np.int64)
    for p in np.unique(photos):
        train = photos != p
        st, _ = choose_strength(clf, X[train], y[train], photos[train])
        loo[~train] = calibrate(clf, X[train], y[train], strength=st).predict_proba_features(X[~train]).argmax(1)
    assert (loo[green] != unripe).sum() <= 3 and (loo == y).mean() >= 0.94  # measured 2 of 75, 0.952
