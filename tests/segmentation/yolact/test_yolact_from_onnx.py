"""``p2ag train segmenter --init model.onnx``: the exported weights back into torch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "src" / "p2ag" / "models" / "yolact_tomato.onnx"


def _image(seed: int = 0, h: int = 300, w: int = 400) -> np.ndarray:
    """Smooth colour blobs (a photo-like input; pure noise would not exercise the masks)."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), (60, 110, 50), np.uint8)
    for _ in range(8):
        c = tuple(int(v) for v in rng.integers(0, 255, 3))
        cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(15, 60)), c, -1)
    return cv2.GaussianBlur(img, (5, 5), 0)


def _torch_outputs(model, img, size):
    from p2ag.segmentation.yolact.postprocess import preprocess

    with torch.no_grad():
        return [t[0].numpy() for t in model(torch.from_numpy(preprocess(img, size)))]


@pytest.fixture(scope="module")
def loaded():
    if not SHIPPED.exists():
        pytest.skip(f"no shipped model at {SHIPPED}")
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.from_onnx import read_onnx_weights
    from p2ag.segmentation.yolact.model import Yolact

    cfg_dict, state = read_onnx_weights(SHIPPED)
    cfg = YolactConfig.from_dict(cfg_dict)
    model = Yolact(cfg)
    missing, unexpected = model.load_state_dict(state, strict=False)
    assert not unexpected and set(missing) == {"semantic.weight", "semantic.bias"}
    return model.eval(), cfg


def test_loaded_torch_model_computes_what_the_onnx_graph_does(loaded):
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    model, cfg = loaded
    img = _image(1)
    ref = YolactOnnxSegmenter(SHIPPED, threads=1).raw(img)
    for a, b in zip(_torch_outputs(model, img, cfg.size), ref):
        assert a.shape == b.shape
        assert np.abs(a - b).max() < 1e-3 * max(1.0, float(np.abs(b).max()))


def test_reexport_of_the_loaded_weights_matches_the_shipped_onnx(loaded, tmp_path):
    from p2ag.segmentation.yolact.export import export_onnx
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    model, cfg = loaded
    ck = tmp_path / "from_onnx.pt"
    torch.save({"config": cfg.to_dict(), "model": model.state_dict(), "state": {"iter": 0, "elapsed": 0.0}}, ck)
    again = export_onnx(ck, tmp_path / "again.onnx")
    a, b = YolactOnnxSegmenter(again, threads=1), YolactOnnxSegmenter(SHIPPED, threads=1)
    img = _image(2)
    for x, y in zip(a.raw(img), b.raw(img)):
        assert np.abs(x - y).max() < 2e-3 * max(1.0, float(np.abs(y).max()))
    ia, ib = a.segment(img), b.segment(img)
    assert len(ia) == len(ib)
    assert np.allclose(ia.scores, ib.scores, atol=1e-3)


def test_batchnorm_calibration_keeps_eval_outputs_and_fits_train_mode(loaded):
    import copy

    from p2ag.segmentation.yolact.from_onnx import calibrate_batchnorm
    from p2ag.segmentation.yolact.postprocess import preprocess

    model, cfg = loaded
    model = copy.deepcopy(model)
    imgs = [_image(s) for s in range(3, 7)]
    before = _torch_outputs(model, imgs[0], cfg.size)
    x = torch.from_numpy(np.concatenate([preprocess(i, cfg.size) for i in imgs]))
    assert calibrate_batchnorm(model, [x]) == 4
    for a, b in zip(_torch_outputs(model, imgs[0], cfg.size), before):
        assert np.abs(a - b).max() < 1e-3 * max(1.0, float(np.abs(b).max()))
    bn = next(m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d))
    assert not torch.allclose(bn.running_var, torch.ones_like(bn.running_var))
    # train mode on the calibration batch (batch statistics = the measured ones) matches eval mode
    with torch.no_grad():
        ev = model(x)[1].numpy()
        model.train()
        tr = torch.softmax(model(x)["conf"], -1).numpy()
    assert np.abs(ev - tr).max() < 1e-3


def test_a_file_that_is_not_a_yolact_onnx_is_refused(tmp_path):
    from p2ag.errors import InputError
    from p2ag.segmentation.yolact.from_onnx import read_onnx_weights

    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    with pytest.raises(InputError, match="bad.onnx"):
        read_onnx_weights(bad)
    with pytest.raises(InputError, match="not found"):
        read_onnx_weights(tmp_path / "missing.onnx")
