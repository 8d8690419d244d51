"""Models that white-balance each image before the features: file format v2, predict-time use, training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from p2ag.classification import RipenessClassifier, shipped_model_path
from p2ag.classification.features import balanced_image, feature_dim, fruit_region, instance_features
from p2ag.classification.model import FORMAT, FORMAT_V2
from p2ag.classification.train import fit_model
from p2ag.colour import ILLUMINANTS, apply_illuminant
from p2ag.errors import InputError
from p2ag.types import Instances


def _scene(seed: int = 0) -> tuple[np.ndarray, Instances]:
    rng = np.random.default_rng(seed)
    rgb = np.clip(np.array([70, 120, 50]) + rng.normal(0, 15, (90, 120, 3)), 0, 255).astype(np.uint8)
    yy, xx = np.mgrid[:90, :120]
    masks = np.stack([(yy - 40) ** 2 + (xx - 35) ** 2 < 15**2, (yy - 50) ** 2 + (xx - 85) ** 2 < 12**2])
    rgb[masks[0]] = (200, 40, 30)
    rgb[masks[1]] = (90, 170, 60)
    return rgb, Instances.from_masks(masks)


def _model(white_balance: str) -> RipenessClassifier:
    rng = np.random.default_rng(0)
    d = feature_dim("colour")
    X = rng.normal(0, 1, (60, d)).astype(np.float32)
    y = np.repeat([0, 1, 2], 20)
    return fit_model("lr", X, y, "colour", white_balance=white_balance)


def test_v2_round_trip_and_v1_stays_v1(tmp_path: Path) -> None:
    for wb, fmt in (("none", FORMAT), ("grey_world", FORMAT_V2)):
        clf = _model(wb)
        path = tmp_path / f"{wb}.npz"
        clf.save(path)
        with np.load(path) as z:
            assert str(z["p2ag_format"]) == fmt and ("white_balance" in z.files) == (wb != "none")
        back = RipenessClassifier.load(path)
        assert back.white_balance == wb and back.meta["white_balance"] == wb
        rgb, inst = _scene()
        assert np.allclose(back.predict_proba(rgb, inst), clf.predict_proba(rgb, inst))
    assert clf.name.endswith("-grey_world")


def test_shipped_models_load(kind: str = "lr") -> None:
    for k in ("lr", "svm", "knn"):
        clf = RipenessClassifier.load(shipped_model_path(k))
        assert clf.white_balance in ("none", "grey_world", "shades_of_grey", "white_patch", "leaf", "shades_of_grey_leaf")


def test_bad_white_balance_entries(tmp_path: Path) -> None:
    arrays = _model("leaf").to_arrays()
    bad = dict(arrays, white_balance=np.array("retinex"))
    np.savez(tmp_path / "a.npz", **bad)
    with pytest.raises(InputError, match="retinex"):
        RipenessClassifier.load(tmp_path / "a.npz")
    v1_with_wb = dict(arrays, p2ag_format=np.array(FORMAT))
    np.savez(tmp_path / "b.npz", **v1_with_wb)
    with pytest.raises(InputError, match="white_balance"):
        RipenessClassifier.load(tmp_path / "b.npz")
    v2_without = {k: v for k, v in arrays.items() if k != "white_balance"}
    np.savez(tmp_path / "c.npz", **v2_without)
    with pytest.raises(InputError, match="white_balance"):
        RipenessClassifier.load(tmp_path / "c.npz")


def test_white_balanced_features_hold_under_a_cast() -> None:
    rgb, inst = _scene()
    cast = apply_illuminant(rgb, ILLUMINANTS["led_purple"])
    plain = instance_features(rgb, inst, "colour")
    raw_shift = np.abs(instance_features(cast, inst, "colour") - plain).mean()
    wb_plain = instance_features(rgb, inst, "colour", "grey_world")
    wb_shift = np.abs(instance_features(cast, inst, "colour", "grey_world") - wb_plain).mean()
    assert wb_shift < 0.5 * raw_shift


def test_fruit_region_uses_boxes_without_masks() -> None:
    m = np.zeros((10, 12), bool)
    m[1:3, 1:3] = True
    region = fruit_region((10, 12), [m, None, np.zeros((10, 12), bool)], np.array([[0, 0, 2, 2], [5, 5, 8, 7], [10, 8, 12, 10]]))
    assert region[1:3, 1:3].all() and region[5:7, 5:8].all() and region[8:10, 10:12].all()
    assert region.sum() == 4 + 6 + 4
    rgb, inst = _scene()
    assert balanced_image(rgb, "none", inst.masks) is rgb
    with pytest.raises(ValueError):
        balanced_image(rgb, "retinex", inst.masks)


def test_two_stage_model_keeps_its_white_balance(tmp_path: Path) -> None:
    from p2ag.classification.train import fit_classifier

    rng = np.random.default_rng(0)
    X = rng.normal(0, 1, (80, feature_dim("colour"))).astype(np.float32)
    y = np.repeat([0, 1, 2, 3], 20)
    clf = fit_classifier("lr", X, y, "colour", two_stage=True, white_balance="leaf")
    path = tmp_path / "m.npz"
    clf.save(path)
    back = RipenessClassifier.load(path)
    assert back.gate is not None and back.white_balance == "leaf" and back.name == "lr-colour-2stage-leaf"


def test_fruit_region_on_the_sampling_grid_equals_the_full_one_subsampled() -> None:
    rng = np.random.default_rng(0)
    for _ in range(100):
        h, w = (int(v) for v in rng.integers(5, 40, 2))
        boxes = rng.uniform(-5, 45, (3, 4))
        boxes[:, 2:] = boxes[:, :2] + rng.uniform(0, 20, (3, 2))
        masks = [None, rng.random((h, w)) < 0.1, np.zeros((h, w), bool)]
        full = fruit_region((h, w), masks, boxes)
        assert np.array_equal(full[::4, ::4], fruit_region((h, w), masks, boxes, stride=4))
