"""Calibration: adapting an LR model to a few crops of a new camera / light (`p2ag train classifier --calibrate`)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from p2ag.classification import RipenessClassifier
from p2ag.classification.features import feature_dim
from p2ag.classification.train import calibrate, fit_model
from p2ag.errors import InputError

D = feature_dim("colour")


def _domain(n_per: int, shift: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = np.random.default_rng(99).normal(0, 1.0, (3, D))
    X = np.concatenate([centres[c] + shift + rng.normal(0, 2.0, (n_per, D)) for c in range(3)]).astype(np.float32)
    return X, np.repeat([0, 1, 2], n_per)


def test_a_few_crops_adapt_the_model_and_strength_holds_it_back() -> None:
    base = fit_model("lr", *_domain(200, np.zeros(D), 0), "colour", white_balance="leaf")
    centres = np.random.default_rng(99).normal(0, 1.0, (3, D))
    shift = 0.6 * (centres[1] - centres[0])  # a cast: every fruit looks a step riper
    Xt, yt = _domain(200, shift, 1)
    acc = lambda clf: float((clf.predict_proba_features(Xt).argmax(1) == yt).mean())  # noqa: E731
    Xc, yc = _domain(8, shift, 2)  # 24 calibration crops
    cal = calibrate(base, Xc, yc, strength=1.0)
    assert acc(base) < 0.85 and acc(cal) > acc(base) + 0.1, (acc(base), acc(cal))
    assert cal.white_balance == "leaf" and cal.meta["calibration"]["crops"] == 24
    stiff = calibrate(base, Xc, yc, strength=1e6)
    assert np.allclose(stiff.params["coef"], base.params["coef"], atol=1e-3)


def test_calibration_errors() -> None:
    X, y = _domain(10, np.zeros(D), 0)
    lr = fit_model("lr", X, y, "colour")
    with pytest.raises(InputError, match="does not know"):
        calibrate(lr, X[:3], np.array([3, 3, 3]))
    with pytest.raises(InputError, match="positive"):
        calibrate(lr, X, y, strength=0)
    with pytest.raises(InputError, match="LR"):
        calibrate(fit_model("knn", X, y, "colour"), X, y)


def _photos(root: Path, tint: tuple[int, int, int], n: int = 3, red_green: bool = False) -> Path:
    (root / "img").mkdir(parents=True)
    colours = {"b_fully_ripened": (200, 30, 30), "b_half_ripened": (220, 140, 40), "b_green": (60, 170, 50)}
    if red_green:
        colours = {"red": (200, 30, 30), "green": (60, 170, 50)}
    images, anns = [], []
    for i in range(n):
        img = np.full((80, 120, 3), (60, 110, 50), np.uint8)
        for j, col in enumerate(colours.values()):
            cv2.circle(img, (20 + 40 * j, 40), 12, tuple(int(min(255, c * t / 255)) for c, t in zip(col, tint)), -1)
            poly = [float(v) for a in np.linspace(0, 2 * np.pi, 16, endpoint=False) for v in (20 + 40 * j + 12 * np.cos(a), 40 + 12 * np.sin(a))]
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": j + 1, "segmentation": [poly],
                         "bbox": [8 + 40 * j, 28, 24, 24], "iscrowd": 0})
        cv2.imwrite(str(root / "img" / f"p{i}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        images.append({"id": i + 1, "file_name": f"p{i}.png", "width": 120, "height": 80})
    cats = [{"id": k + 1, "name": name} for k, name in enumerate(colours)]
    (root / "a.json").write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}))
    return root / "a.json"


def test_calibrate_command(tmp_path: Path, run_cli) -> None:
    base_ann = _photos(tmp_path / "base", (255, 255, 255), 6)
    base = tmp_path / "base.npz"
    r = run_cli("train", "classifier", "--data", f"{base_ann}:{tmp_path / 'base' / 'img'}", "--split", "all",
                "--features", "colour", "--white-balance", "grey_world", "--illuminant-copies", "1", "--out", base)
    assert r.returncode == 0, r.stderr
    clf = RipenessClassifier.load(base)
    assert clf.white_balance == "grey_world" and clf.meta["illuminant_copies"] == 1
    assert sum(clf.meta["train_counts"].values()) == 6 * 3 * 2  # every crop twice: as it is and under a random light
    mine = _photos(tmp_path / "mine", (255, 120, 230))
    out = tmp_path / "mine.npz"
    r = run_cli("train", "classifier", "--calibrate", f"{mine}:{tmp_path / 'mine' / 'img'}", "--init", base, "--out", out)
    assert r.returncode == 0, r.stderr
    cal = RipenessClassifier.load(out)
    assert cal.white_balance == "grey_world" and cal.meta["calibration"]["crops"] == 9
    assert cal.meta["calibration"]["strength_chosen_by"] == "cross-validation"
    assert "chosen by leave-one-photo-out cross-validation" in r.stderr and "half_ripe" in r.stderr
    # a red/green data set: a ripe/unripe model, the per-class report names only those; a strength set by hand is kept
    rg = _photos(tmp_path / "rg", (255, 120, 230), red_green=True)
    r = run_cli("train", "classifier", "--calibrate", f"{rg}:{tmp_path / 'rg' / 'img'}", "--init", base,
                "--calibrate-strength", "2", "--out", tmp_path / "rg.npz")
    assert r.returncode == 0, r.stderr
    rgm = RipenessClassifier.load(tmp_path / "rg.npz")
    assert rgm.labels == ("ripe", "unripe") and rgm.meta["calibration"]["strength"] == 2.0
    assert "classes of the new model: ripe, unripe" in r.stderr and "half_ripe" not in r.stderr and "set by --calibrate-strength" in r.stderr
    r = run_cli("train", "classifier", "--calibrate", f"{mine}:{tmp_path / 'mine' / 'img'}", "--data",
                f"{base_ann}:{tmp_path / 'base' / 'img'}", "--out", tmp_path / "x.npz")
    assert r.returncode == 2 and "leave out --data" in r.stderr and not (tmp_path / "x.npz").exists()
    r = run_cli("train", "classifier", "--data", f"{base_ann}:{tmp_path / 'base' / 'img'}", "--white-balance", "retinex",
                "--out", tmp_path / "y.npz")
    assert r.returncode == 2 and "--white-balance" in r.stderr


def test_a_red_green_dataset_gives_a_ripe_unripe_model() -> None:
    from p2ag import LABELS
    from p2ag.classification.train import fit_classifier

    rng = np.random.default_rng(4)
    centres = rng.normal(0, 1.0, (4, D))
    X = np.concatenate([centres[c] + rng.normal(0, 1.0, (40, D)) for c in range(4)]).astype(np.float32)
    y = np.repeat([0, 1, 2, 3], 40)
    for base in (fit_model("lr", X, y, "colour"), fit_classifier("lr", X, y, "colour", two_stage=True)):
        sel = np.isin(y, [0, 2])  # red -> ripe, green -> unripe
        cal = calibrate(base, X[sel], y[sel], strength=1.0)
        assert cal.classes.tolist() == [0, 2] and cal.gate is None and cal.labels == ("ripe", "unripe")
        p = cal.predict_proba_features(X)
        assert np.all(p[:, [LABELS.index("half_ripe"), LABELS.index("rotten")]] == 0)
        assert np.allclose(p.sum(1), 1) and cal.meta["calibration"]["classes"] == ["ripe", "unripe"]
    # rotten crops with a two-stage base: the gate stays
    two = fit_classifier("lr", X, y, "colour", two_stage=True)
    keep = calibrate(two, X[y != 1], y[y != 1], strength=1.0)
    assert keep.gate is two.gate and keep.classes.tolist() == [0, 2]
    with pytest.raises(InputError, match="two classes"):
        calibrate(base, X[y == 0], y[y == 0])


def test_the_strength_is_chosen_by_leave_one_photo_out_cross_validation() -> None:
    from p2ag.classification.train import STRENGTHS, choose_strength, cross_validate

    base = fit_model("lr", *_domain(200, np.zeros(D), 0), "colour")
    centres = np.random.default_rng(99).normal(0, 1.0, (3, D))
    # a new light that moves every class a long way: the crops must be trusted (a small strength)
    Xs, ys = _domain(16, 1.2 * (centres[1] - centres[0]), 3)
    photos = np.arange(ys.size) % 6
    st, scores = choose_strength(base, Xs, ys, photos)
    assert set(scores) == set(STRENGTHS) and st <= 1.0 and scores[st] > scores[100.0] + 0.1, scores
    # the base model's own domain with shuffled labels: the crops teach nothing, stay near the base model
    Xn, yn = _domain(16, np.zeros(D), 4)
    yn = np.random.default_rng(0).permutation(yn)
    st, scores = choose_strength(base, Xn, yn, photos)
    assert st >= 10.0, scores
    # every crop is predicted by a fit that did not see its photo: hold one photo's crops' labels out
    preds = cross_validate(base, Xs, ys, photos, (0.1,))
    ys2 = ys.copy()
    ys2[photos == 0] = np.where(ys2[photos == 0] == 0, 1, 0)  # mislabel photo 0 only: its own predictions do not follow
    again = cross_validate(base, Xs, ys2, photos, (0.1,))
    assert np.array_equal(preds[0.1][photos == 0], again[0.1][photos == 0])


def test_a_box_only_export_of_a_labelling_tool_calibrates(tmp_path: Path, run_cli) -> None:
    """The README's grower workflow: boxes labelled Red / Green in CVAT ("COCO 1.0") or Label Studio ("COCO"):
    empty segmentations, an ``info`` / ``licenses`` block, 0-based category ids, file names under
    ``images/`` (Label Studio) that the image folder holds by their base name."""
    base_ann = _photos(tmp_path / "base", (255, 255, 255), 4)
    base = tmp_path / "base.npz"
    r = run_cli("train", "classifier", "--data", f"{base_ann}:{tmp_path / 'base' / 'img'}", "--split", "all",
                "--features", "colour", "--white-balance", "shades_of_grey_leaf", "--out", base)
    assert r.returncode == 0, r.stderr
    mine = _photos(tmp_path / "mine", (255, 120, 230), red_green=True)
    coco = json.loads(mine.read_text())
    for a in coco["annotations"]:
        a["segmentation"], a["area"], a["category_id"] = [], float(a["bbox"][2] * a["bbox"][3]), a["category_id"] - 1
    coco["categories"] = [{"id": c["id"] - 1, "name": c["name"].capitalize(), "supercategory": ""} for c in coco["categories"]]
    for im in coco["images"]:
        im["file_name"] = "images/" + im["file_name"]
    coco["info"], coco["licenses"] = {"description": "exported"}, [{"id": 0, "name": "", "url": ""}]
    export = tmp_path / "result.json"
    export.write_text(json.dumps(coco))
    out = tmp_path / "mine.npz"
    r = run_cli("train", "classifier", "--calibrate", f"{export}:{tmp_path / 'mine' / 'img'}", "--init", base, "--out", out)
    assert r.returncode == 0, r.stderr
    cal = RipenessClassifier.load(out)
    assert cal.labels == ("ripe", "unripe") and cal.white_balance == "shades_of_grey_leaf"
    assert cal.meta["calibration"]["counts"] == {"ripe": 3, "unripe": 3}
    assert "recall" in r.stderr and "classes of the new model: ripe, unripe" in r.stderr


def test_a_strength_that_wins_by_one_crop_does_not_beat_a_larger_one(monkeypatch) -> None:
    """On a few photos one crop is no evidence: the largest strength within one crop (of the largest class) of
    the best is chosen; ``within_one_crop=False`` takes the best score strictly."""
    import p2ag.classification.train as train

    y = np.array([0] * 5 + [2] * 8)
    right = y.copy()
    one_off = y.copy()
    one_off[5] = 0  # one crop of the larger class (8) wrong: the score drops by 1 / (2 * 8)
    two_off = one_off.copy()
    two_off[6] = 0
    monkeypatch.setattr(train, "cross_validate", lambda base, X, y, groups, strengths: {1.0: right, 100.0: one_off, 1000.0: two_off})
    base = fit_model("lr", *_domain(50, np.zeros(D), 0), "colour")
    X = np.zeros((y.size, D))
    st, scores = train.choose_strength(base, X, y, np.arange(y.size), (1.0, 100.0, 1000.0))
    assert scores[1.0] == 1.0 and scores[100.0] == pytest.approx(1 - 1 / 16, abs=1e-6) and st == 100.0
    st, _ = train.choose_strength(base, X, y, np.arange(y.size), (1.0, 100.0, 1000.0), within_one_crop=False)
    assert st == 1.0
