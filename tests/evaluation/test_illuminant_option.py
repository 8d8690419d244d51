"""``--illuminant NAME`` of `p2ag eval segmentation` and `p2ag eval classification`: the cast reaches inference."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from p2ag.colour import ILLUMINANTS, apply_illuminant, illuminant_named
from p2ag.errors import InputError
from p2ag.types import Instances


def _one_image(root: Path) -> tuple[Path, np.ndarray]:
    rgb = np.zeros((64, 64, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 180, 120, 90
    cv2.circle(rgb, (20, 20), 10, (200, 40, 30), -1)
    cv2.imwrite(str(root / "a.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    poly = [float(v) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False) for v in (20 + 9 * np.cos(a), 20 + 9 * np.sin(a))]
    gt = {"images": [{"id": 1, "file_name": "a.png", "width": 64, "height": 64}],
          "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": [poly], "bbox": [11, 11, 18, 18],
                           "area": 254.0, "iscrowd": 0}],
          "categories": [{"id": 1, "name": "b_fully_ripened"}]}
    ann = root / "gt.json"
    ann.write_text(json.dumps(gt))
    return ann, rgb


class _Recorder:
    name = "recorder"

    def __init__(self):
        self.seen: list[np.ndarray] = []

    def segment(self, rgb):
        self.seen.append(rgb.copy())
        return Instances.empty(*rgb.shape[:2])


@pytest.mark.parametrize("name", ["none", "led_purple"])
def test_segmentation_eval_casts_every_image(tmp_path, monkeypatch, name):
    import p2ag.segmentation as segmentation
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    ann, rgb = _one_image(tmp_path)
    rec = _Recorder()
    monkeypatch.setattr(segmentation, "make_segmenter", lambda *a, **k: rec)
    rep = evaluate_segmentation(tmp_path, ann, tmp_path / "r.json", progress=False, illuminant=name)
    assert rep["illuminant"] == name
    assert np.array_equal(rec.seen[0], apply_illuminant(rgb, ILLUMINANTS[name]))
    if name != "none":
        assert not np.array_equal(rec.seen[0], rgb)


def test_classification_eval_casts_the_crops(tmp_path):
    from p2ag.commands.classifier import run_eval_classification
    from p2ag.classification.data import Source, load_crops

    ann, _ = _one_image(tmp_path)
    src = Source(ann, tmp_path)
    plain = load_crops(src, ["colour"]).features["colour"]
    cast = load_crops(src, ["colour"], transform=lambda im: apply_illuminant(im, ILLUMINANTS["led_purple"])).features["colour"]
    assert plain.shape == cast.shape == (1, plain.shape[1]) and not np.allclose(plain, cast)
    rep = run_eval_classification(tmp_path, ann, tmp_path / "r.json", model="lr", illuminant="led_purple")
    assert rep["illuminant"] == "led_purple" and rep["crops"] == 1


def test_unknown_illuminant(tmp_path, run_cli):
    with pytest.raises(InputError, match="led_purple"):
        illuminant_named("sodium")
    ann, _ = _one_image(tmp_path)
    r = run_cli("eval", "classification", "--images", tmp_path, "--annotations", ann, "--out", tmp_path / "r.json",
                "--illuminant", "sodium")
    assert r.returncode == 2 and "unknown illuminant" in r.stderr and not (tmp_path / "r.json").exists()


def test_cli_help_names_every_illuminant():
    from p2ag import cli

    assert all(n in cli._ILLUMINANT_HELP for n in ILLUMINANTS)


def test_classification_eval_reads_each_models_white_balance(tmp_path):
    """The eval's crops go through the model's own white balance, as RipenessClassifier.predict does."""
    from p2ag.classification import RipenessClassifier
    from p2ag.commands.classifier import run_eval_classification
    from p2ag.classification.data import CropSet
    from p2ag.classification.evaluate import evaluate
    from p2ag.classification.train import fit_model
    from p2ag.io.coco import CocoDataset
    from p2ag.io.frames import read_rgb

    ann, _ = _one_image(tmp_path)
    clf = RipenessClassifier.load(None)
    for light in ("none", "led_purple"):
        rep = run_eval_classification(tmp_path, ann, tmp_path / "r.json", model="lr", illuminant=light)
        ds = CocoDataset.load(ann)
        rgb = apply_illuminant(read_rgb(tmp_path / "a.png"), ILLUMINANTS[light])
        mask = ds.mask(ds.annotations(1)[0])
        probs = clf.predict_proba(rgb, Instances.from_masks(mask[None]))
        assert rep["models"]["lr"]["accuracy"] == float(clf.labels_of(probs)[0] == "ripe")
    rng = np.random.default_rng(0)
    X, y = rng.normal(0, 1, (30, 98)).astype(np.float32), np.repeat([0, 1, 2], 10)
    wb_model = fit_model("lr", X, y, "colour", white_balance="leaf")
    good = CropSet({"colour": X}, y)
    assert evaluate({"m": wb_model}, {"leaf": good})["m"]["accuracy"] == pytest.approx(
        float((wb_model.predict_proba_features(X).argmax(1) == y).mean()))
    with pytest.raises(ValueError, match="white-balances"):
        evaluate({"m": wb_model}, good)
    with pytest.raises(ValueError, match="white balance"):
        evaluate({"m": wb_model}, {"none": good})
