"""Training augmentation: strong colour, scale and crop, copy-paste (masks follow the pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.segmentation.yolact.data import AugmentOptions, augment

BG, FRUIT, DONOR = 30, 220, 180


def _sample(h=90, w=120, boxes=((20, 30, 22, 22),), value=FRUIT, seed=0):
    """Grey background with grey squares (x, y, side, side): every cast keeps them brighter than it."""
    img = np.full((h, w, 3), BG, np.uint8)
    masks = []
    for x, y, sw, sh in boxes:
        m = np.zeros((h, w), bool)
        m[y:y + sh, x:x + sw] = True
        img[m] = value
        masks.append(m)
    return {"image": img, "masks": np.stack(masks), "labels": np.zeros(len(masks), np.int64)}


def _bright(img):
    v = img.astype(float).mean(-1)
    return v > v.min() + 0.35 * (v.max() - v.min())


def test_strong_augmentation_keeps_masks_on_their_pixels():
    opts = AugmentOptions(colour="strong", scale="strong", copy_paste=0.0)
    sample = _sample()
    zoomed_out = 0
    for seed in range(40):
        img, masks, labels = augment(sample, 96, np.random.default_rng(seed), options=opts)
        assert img.shape == (96, 96, 3) and img.dtype == np.uint8 and masks.shape[1:] == (96, 96)
        assert len(labels) == len(masks) <= 1
        if len(masks) and masks[0].sum() > 30:
            b = _bright(img)
            assert (b & masks[0]).sum() / masks[0].sum() > 0.85, seed
            assert (b & ~masks[0]).sum() <= 0.15 * b.sum() + 8, seed
            zoomed_out += masks[0].sum() < 0.6 * (22 * 96 / 120) * (22 * 96 / 90)
    assert zoomed_out, "the strong scale augmentation also makes fruit smaller"


def test_strong_colour_changes_colour_basic_does_not_cast():
    rng_img = np.random.default_rng(0).integers(0, 255, (32, 32, 3)).astype(np.uint8)
    sample = {"image": rng_img, "masks": np.zeros((0, 32, 32), bool), "labels": np.zeros(0, np.int64)}
    g_over_r = []
    for seed in range(30):
        img, _, _ = augment(sample, 32, np.random.default_rng(seed), options=AugmentOptions(scale="basic", copy_paste=0))
        m = img.reshape(-1, 3).astype(float).mean(0)
        g_over_r.append(m[1] / max(m[0], 1))
    assert min(g_over_r) < 0.7 * max(g_over_r)  # LED casts and white-balance shifts happen


def test_copy_paste_adds_fruit_with_masks_on_them():
    opts = AugmentOptions(colour="basic", scale="basic", copy_paste=1.0)
    sample = _sample(boxes=((10, 10, 20, 20), (70, 50, 25, 20)))
    donor = _sample(boxes=((40, 20, 24, 24), (5, 60, 18, 18)), value=DONOR)
    pasted = 0
    for seed in range(20):
        img, masks, labels = augment(sample, 120, np.random.default_rng(seed), options=opts, donors=[donor])
        assert len(masks) == len(labels)
        pasted += len(masks) > 2
        union = masks.any(0)
        assert (masks.sum(0) <= 1).all()  # a pasted fruit takes the pixels of what it covers
        for m in masks:
            assert (_bright(img) & m).sum() / m.sum() > 0.85
        b = _bright(img)
        assert (b & ~union).sum() <= 0.1 * b.sum() + 10
    assert pasted >= 5


def test_dataset_augmentation_is_seeded():
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.data import TrainDataset

    cfg = YolactConfig(backbone="slim", size=128, fpn_channels=32, num_prototypes=8, proto_channels=32, head_channels=32)
    samples = [_sample(seed=i, boxes=((10 + 5 * i, 20, 20, 20),)) for i in range(4)]
    opts = AugmentOptions()
    a, b = TrainDataset(samples, cfg, 5, augment_options=opts), TrainDataset(samples, cfg, 5, augment_options=opts)
    for i in range(4):
        x, y = a[i], b[i]
        assert np.array_equal(x["image"], y["image"]) and np.array_equal(x["proto_masks"], y["proto_masks"])
    b.epoch = 1
    assert any(not np.array_equal(a[i]["image"], b[i]["image"]) for i in range(4))


def test_bad_augmentation_options_are_refused():
    with pytest.raises(InputError, match="colour"):
        AugmentOptions(colour="vivid")
    with pytest.raises(InputError, match="scale"):
        AugmentOptions(scale="huge")
    with pytest.raises(InputError, match="copy-paste"):
        AugmentOptions(copy_paste=1.5)


def _tiny_coco(tmp_path, n=3):
    import json

    import cv2

    images, anns = [], []
    for i in range(n):
        s = _sample(h=96, w=128, boxes=((10 + 20 * i, 20, 30, 30), (80, 50, 24, 24)))
        cv2.imwrite(str(tmp_path / f"im{i}.png"), s["image"])
        images.append({"id": i + 1, "file_name": f"im{i}.png", "width": 128, "height": 96})
        for m in s["masks"]:
            ys, xs = np.nonzero(m)
            x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1, "bbox": [x0, y0, x1 - x0, y1 - y0],
                         "area": float(m.sum()), "iscrowd": 0, "segmentation": [[x0, y0, x1, y0, x1, y1, x0, y1]]})
    ann = tmp_path / "gt.json"
    ann.write_text(json.dumps({"images": images, "annotations": anns, "categories": [{"id": 1, "name": "tomato"}]}))
    return ann


def test_train_cli_refuses_bad_augmentation_before_making_the_run_folder(tmp_path):
    import subprocess
    import sys

    ann = _tiny_coco(tmp_path)
    out = tmp_path / "run"
    for bad in (["--colour-aug", "vivid"], ["--scale-aug", "huge"]):
        r = subprocess.run([sys.executable, "-m", "p2ag.cli", "train", "segmenter", "--train", f"{ann}:{tmp_path}",
                            "--out", str(out), "--iters", "1", *bad], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and bad[0].split("-")[2] in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not out.exists()


@pytest.mark.slow
def test_training_continues_from_the_shipped_onnx(tmp_path):
    """--init models/yolact_tomato.onnx: the checkpoint starts from its weights (not from scratch)."""
    from pathlib import Path

    torch = pytest.importorskip("torch")
    shipped = Path(__file__).resolve().parents[3] / "src" / "p2ag" / "models" / "yolact_tomato.onnx"
    if not shipped.exists():
        pytest.skip("no shipped model")
    from p2ag.segmentation.yolact.data import parse_spec
    from p2ag.segmentation.yolact.from_onnx import read_onnx_weights
    from p2ag.segmentation.yolact.train import TrainOptions, read_checkpoint, train

    ann = _tiny_coco(tmp_path)
    opt = TrainOptions(train=[parse_spec(f"{ann}:{tmp_path}")], val=None, out=tmp_path / "run", iters=1, batch=2,
                       lr=1e-9, threads=1, workers=0, init=shipped, augment=AugmentOptions())
    ck = read_checkpoint(train(opt))
    assert ck["augment"]["colour"] == "strong" and ck["init"] == str(shipped)
    _, state = read_onnx_weights(shipped)
    w = "backbone.stages.3.1.c2.weight"  # a folded conv: its weights are the graph's (lr ~ 0)
    assert torch.allclose(ck["model"][w], state[w], atol=1e-6)
    assert ck["model"]["head.conf.bias"].shape == state["head.conf.bias"].shape
    assert torch.allclose(ck["model"]["head.conf.bias"], state["head.conf.bias"], atol=1e-6)
