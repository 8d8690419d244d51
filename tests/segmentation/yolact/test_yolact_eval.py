"""COCO metrics, dataset specs and the `p2ag eval segmentation` / `p2ag train segmenter` commands' errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.evaluation.coco_metrics import coco_ap
from p2ag.types import Instances


def _square(x, y, s, h=64, w=64):
    m = np.zeros((h, w), bool)
    m[y:y + s, x:x + s] = True
    return m


def _gt(with_masks=True):
    anns = []
    for k, (x, y, s, cat) in enumerate([(5, 5, 20, 1), (35, 30, 15, 2)]):
        a = {"id": k + 1, "image_id": 7, "category_id": cat, "bbox": [x, y, s, s], "area": s * s, "iscrowd": 0}
        if with_masks:
            a["segmentation"] = [[x, y, x + s, y, x + s, y + s, x, y + s]]
        anns.append(a)
    return {"images": [{"id": 7, "file_name": "a.png", "width": 64, "height": 64}], "annotations": anns,
            "categories": [{"id": 1, "name": "b_fully_ripened"}, {"id": 2, "name": "b_green"}]}


def test_perfect_and_empty_predictions():
    gt = _gt()
    perfect = Instances.from_masks(np.stack([_square(5, 5, 20), _square(35, 30, 15)]), scores=np.array([0.9, 0.8]))
    r = coco_ap(gt, {7: perfect})
    assert r["mask_ap"] == pytest.approx(1.0) and r["box_ap50"] == pytest.approx(1.0)
    r0 = coco_ap(gt, {7: Instances.empty(64, 64)})
    assert r0["mask_ap"] == 0.0 and r0["box_ap"] == 0.0
    # one of two found: AP50 of about half
    half = Instances.from_masks(np.stack([_square(5, 5, 20)]))
    assert 0.4 < coco_ap(gt, {7: half})["mask_ap50"] < 0.6


def test_boxes_only_gives_null_mask_metrics():
    gt = _gt(with_masks=False)
    pred = Instances.from_masks(np.stack([_square(5, 5, 20), _square(35, 30, 15)]))
    r = coco_ap(gt, {7: pred})
    assert r["mask_ap"] is None and r["mask_ap50"] is None and r["box_ap50"] == pytest.approx(1.0)


def test_class_mapped_metrics():
    gt = _gt()
    pred = Instances.from_masks(np.stack([_square(5, 5, 20), _square(35, 30, 15)]))
    cls = {"b_fully_ripened": "ripe", "b_green": "unripe"}
    right = coco_ap(gt, {7: pred}, gt_class=cls.get, pred_class=lambda inst, i: ["ripe", "unripe"][i])
    wrong = coco_ap(gt, {7: pred}, gt_class=cls.get, pred_class=lambda inst, i: ["unripe", "ripe"][i])
    assert right["mask_ap"] == pytest.approx(1.0) and wrong["mask_ap"] == 0.0


def test_parse_spec_and_split(tmp_path):
    from p2ag.segmentation.yolact.data import parse_spec

    ann = tmp_path / "a.json"
    ann.write_text("{}")
    s = parse_spec(f"{ann}:{tmp_path}:val")
    assert s.split == "val" and s.images == tmp_path
    assert parse_spec(f"{ann}:{tmp_path}").split is None
    with pytest.raises(InputError, match="COCO_JSON:IMAGE_DIR"):
        parse_spec(str(ann))
    with pytest.raises(InputError, match="not found"):
        parse_spec(f"{tmp_path}/missing.json:{tmp_path}")


def test_augment_keeps_masks_aligned():
    from p2ag.segmentation.yolact.data import augment

    img = np.zeros((80, 120, 3), np.uint8)
    m = _square(30, 20, 30, 80, 120)
    img[m] = 255
    sample = {"image": img, "masks": m[None], "labels": np.zeros(1, np.int64)}
    for seed in range(10):
        out_img, out_m, labs = augment(sample, 128, np.random.default_rng(seed), train=True)
        assert out_img.shape == (128, 128, 3) and out_m.shape[1:] == (128, 128)
        if len(out_m):
            bright = out_img.mean(-1) > 100
            assert (bright & out_m[0]).sum() / out_m[0].sum() > 0.9


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "p2ag.cli", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_eval_cli_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = _cli("eval", "segmentation", "--images", tmp_path, "--annotations", bad, "--out", tmp_path / "r.json",
             "--segmenter", "classical")
    assert r.returncode == 2 and "bad.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    gt = _gt()
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps(gt))
    r = _cli("eval", "segmentation", "--images", tmp_path, "--annotations", ann, "--out", tmp_path / "r.json",
             "--segmenter", "classical")
    assert r.returncode == 2 and "a.png" in r.stderr and "missing" in r.stderr
    assert not (tmp_path / "r.json").exists()
    model = tmp_path / "m.onnx"
    model.write_bytes(b"garbage")
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((64, 64, 3), np.uint8))
    r = _cli("eval", "segmentation", "--images", tmp_path, "--annotations", ann, "--out", tmp_path / "r.json",
             "--model", model)
    assert r.returncode == 2 and "m.onnx: not a valid ONNX model" in r.stderr
    assert not (tmp_path / "r.json").exists()


def test_eval_cli_classical_writes_report(tmp_path):
    img = np.full((64, 64, 3), (40, 120, 40), np.uint8)
    img[_square(5, 5, 20)] = (200, 30, 30)
    cv2.imwrite(str(tmp_path / "a.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps(_gt()))
    r = _cli("eval", "segmentation", "--images", tmp_path, "--annotations", ann, "--out", tmp_path / "r.json",
             "--segmenter", "classical")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["images"] == 1 and rep["instances"] == 2 and rep["segmenter"] == "classical"
    assert set(rep["agnostic"]) == {"mask_ap", "mask_ap50", "mask_ap75", "box_ap", "box_ap50"}
    assert rep["ms_per_image"] > 0 and rep["ms_per_image_runtime"] == rep["ms_per_image"]
    assert rep["runtime_score_threshold"] is None  # no threshold of its own: timed once
    if rep["ripeness"] is not None:  # the shipped classifier labelled the masks: the summary line says both blocks
        assert "ripeness mask AP" in r.stderr and "scored by class" in r.stderr


def test_train_cli_bad_spec(tmp_path):
    r = _cli("train", "segmenter", "--train", "nothing", "--out", tmp_path / "run")
    assert r.returncode == 2 and "COCO_JSON:IMAGE_DIR" in r.stderr


class _HeadSegmenter:
    """A segmenter with the four ripeness classes that returns the two ground-truth squares."""

    name = "fake-head"
    class_names = ["ripe", "half_ripe", "unripe", "rotten"]

    def __init__(self, class_ids):
        self.class_ids = class_ids

    def segment(self, rgb):
        masks = np.stack([_square(5, 5, 20), _square(35, 30, 15)])
        boxes = np.array([[5, 5, 25, 25], [35, 30, 50, 45]], np.float32)
        return Instances(masks=masks, boxes=boxes, scores=np.array([0.9, 0.8], np.float32),
                         class_ids=np.array(self.class_ids))


@pytest.mark.parametrize("class_ids, expected_ap50", [([0, 2], 1.0), ([2, 0], 0.0)])
def test_a_ripeness_head_is_scored_on_its_own_labels(tmp_path, monkeypatch, class_ids, expected_ap50):
    import p2ag.segmentation as segmentation
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((64, 64, 3), np.uint8))
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps(_gt()))  # b_fully_ripened -> ripe, b_green -> unripe
    monkeypatch.setattr(segmentation, "make_segmenter", lambda *a, **k: _HeadSegmenter(class_ids))
    rep = evaluate_segmentation(tmp_path, ann, tmp_path / "r.json", progress=False)
    assert rep["classifier"] == "segmenter's ripeness head"
    assert rep["agnostic"]["mask_ap50"] == pytest.approx(1.0)
    assert rep["ripeness"]["mask_ap50"] == pytest.approx(expected_ap50)


def test_dataset_categories_map_onto_the_model_classes():
    from p2ag import LABELS
    from p2ag.segmentation.yolact.data import category_to_class

    four = list(LABELS)
    assert [category_to_class(n, four) for n in ("b_fully_ripened", "l_half_ripened", "b_green", "NG", "red", "leaf")] == \
        [0, 1, 2, 3, 0, None]
    assert category_to_class("leaf", ["tomato"]) == 0  # one class: everything annotated is a tomato
    assert category_to_class("b_green", ["ripe", "half_ripe"]) is None  # a class the model does not have


class _ThresholdSegmenter:
    """A segmenter with its own score threshold that records the threshold of every call."""

    name = "fake-threshold"
    class_names = ["tomato"]

    def __init__(self):
        self.score_threshold = 0.3
        self.calls: list[float] = []

    def segment(self, rgb):
        self.calls.append(self.score_threshold)
        return Instances(masks=np.stack([_square(5, 5, 20)]), boxes=np.array([[5, 5, 25, 25]], np.float32),
                         scores=np.array([0.9], np.float32), class_ids=np.array([0]))


def test_eval_times_the_ap_run_and_the_runtime_setting_apart(tmp_path, monkeypatch):
    import p2ag.segmentation as segmentation
    from p2ag.evaluation.segmentation_eval import AP_SCORE_THRESHOLD, evaluate_segmentation

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((64, 64, 3), np.uint8))
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps(_gt()))
    seg = _ThresholdSegmenter()
    monkeypatch.setattr(segmentation, "make_segmenter", lambda *a, **k: seg)
    rep = evaluate_segmentation(tmp_path, ann, tmp_path / "r.json", progress=False)
    assert seg.calls == [AP_SCORE_THRESHOLD, 0.3]  # one AP pass, one pass at the model's own threshold
    assert rep["score_threshold"] == AP_SCORE_THRESHOLD and rep["runtime_score_threshold"] == 0.3
    assert rep["ms_per_image"] > 0 and rep["ms_per_image_runtime"] > 0
    assert json.loads((tmp_path / "r.json").read_text())["ms_per_image_runtime"] == rep["ms_per_image_runtime"]


class _FakeClassifier:
    """Square 0 (a ripe fruit) is called unripe at 0.55 (ripe 0.45); square 1 (unripe) unripe at 1.0."""

    name = "fake-clf"

    def predict(self, rgb, inst):
        probs = np.array([[0.45, 0.0, 0.55, 0.0], [0.0, 0.0, 1.0, 0.0]])[: len(inst)]
        return ["unripe"] * len(inst), probs


def test_ripeness_scored_ranks_each_mask_in_every_likely_class(tmp_path, monkeypatch):
    import p2ag.evaluation.segmentation_eval as se
    import p2ag.segmentation as segmentation

    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((64, 64, 3), np.uint8))
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps(_gt()))  # square 0 ripe, square 1 unripe
    seg = _HeadSegmenter([0, 0])
    seg.class_names = ["tomato"]  # no ripeness head: the classifier labels the masks
    monkeypatch.setattr(segmentation, "make_segmenter", lambda *a, **k: seg)
    monkeypatch.setattr(se, "_ripeness_classifier", lambda path: _FakeClassifier())
    rep = se.evaluate_segmentation(tmp_path, ann, tmp_path / "r.json", progress=False)
    # top-1 labels: no ripe detection (ripe AP 0) and unripe ranks the wrong mask first (AP50 0.5): mean 0.25
    assert rep["ripeness"]["mask_ap50"] == pytest.approx(0.25, abs=0.01)
    # by class: ripe holds square 0 at 0.9 * 0.45 (AP 1); unripe ranks square 1 (0.8) above square 0 (0.495)
    assert rep["ripeness_scored"]["mask_ap50"] == pytest.approx(1.0)


def test_scored_by_class_repeats_masks_with_score_times_probability():
    from p2ag.evaluation.segmentation_eval import scored_by_class

    inst = _HeadSegmenter([0, 0]).segment(None)
    out, names = scored_by_class(inst, np.array([[0.7, 0.3, 0.0, 0.0], [0.04, 0.0, 0.96, 0.0]]), ("r", "h", "u", "x"))
    assert names == ["r", "h", "u"]  # 0.04 is under SCORED_MIN_P
    np.testing.assert_allclose(out.scores, [0.9 * 0.7, 0.9 * 0.3, 0.8 * 0.96], rtol=1e-6)
    assert np.array_equal(out.masks[2], inst.masks[1]) and np.array_equal(out.boxes[:2], inst.boxes[[0, 0]])
    empty, none = scored_by_class(inst, np.zeros((2, 4)), ("r", "h", "u", "x"))
    assert len(empty) == 0 and none == []
