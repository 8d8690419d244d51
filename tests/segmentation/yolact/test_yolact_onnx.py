"""Export to ONNX: the onnxruntime outputs agree with torch; the runtime segmenter and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from p2ag.errors import InputError

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.model import Yolact

    torch.manual_seed(0)
    cfg = YolactConfig(backbone="slim", size=160)
    model = Yolact(cfg)
    # give BatchNorm non-trivial statistics so the comparison means something
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.rand(2, 3, 160, 160) * 255)
        for p in model.parameters():  # wake up the zero-initialised residual branches
            p.add_(torch.randn_like(p) * 0.01)
    path = tmp_path_factory.mktemp("ck") / "tiny.pt"
    torch.save({"config": cfg.to_dict(), "model": model.state_dict(), "state": {"iter": 0, "elapsed": 0.0}}, path)
    return path


def test_onnx_matches_torch(tiny_checkpoint, tmp_path):
    import onnxruntime as ort

    from p2ag.segmentation.yolact.export import export_onnx, load_checkpoint

    onnx_path = export_onnx(tiny_checkpoint, tmp_path / "m.onnx", fp16_weights=False)
    model, cfg, _ = load_checkpoint(tiny_checkpoint)
    x = (np.random.default_rng(1).uniform(0, 255, (1, 3, 160, 160))).astype(np.float32)
    with torch.no_grad():
        ref = [t.numpy() for t in model(torch.from_numpy(x))]
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": x})
    for r, g, name in zip(ref, got, ("loc", "conf", "coef", "proto")):
        assert r.shape == g.shape, name
        np.testing.assert_allclose(g, r, atol=2e-4, rtol=1e-3, err_msg=name)


def test_runtime_segmenter_fp16_weights(tiny_checkpoint, tmp_path):
    from p2ag.segmentation import make_segmenter
    from p2ag.segmentation.yolact.export import export_onnx

    p32 = export_onnx(tiny_checkpoint, tmp_path / "m32.onnx", fp16_weights=False)
    p16 = export_onnx(tiny_checkpoint, tmp_path / "m16.onnx", fp16_weights=True, score_threshold=0.0)
    assert p16.stat().st_size < 0.6 * p32.stat().st_size
    seg = make_segmenter("yolact", p16, threads=1)
    assert seg.name == "yolact" and seg.size == 160 and seg.class_names == ["tomato"]
    rgb = np.random.default_rng(0).integers(0, 256, (90, 130, 3), dtype=np.uint8)
    inst = seg.segment(rgb)
    assert inst.masks.shape[1:] == (90, 130) and inst.masks.dtype == bool
    assert inst.boxes.dtype == np.float32 and len(inst) <= 100
    if len(inst):
        assert (inst.boxes[:, 2] <= 130).all() and (inst.boxes[:, 3] <= 90).all()
        assert np.all(np.diff(inst.scores) <= 0)
    # fp16 storage changes the outputs only a little
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    a = YolactOnnxSegmenter(p32, threads=1).raw(rgb)
    b = seg.raw(rgb)
    np.testing.assert_allclose(a[1], b[1], atol=5e-3)


def test_runtime_rejects_bad_model_files(tmp_path):
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    with pytest.raises(InputError, match="not found"):
        YolactOnnxSegmenter(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a model")
    with pytest.raises(InputError, match="junk.onnx: not a valid ONNX model"):
        YolactOnnxSegmenter(junk)


def test_runtime_rejects_onnx_without_metadata(tmp_path):
    import onnx
    from onnx import TensorProto, helper

    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    g = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    path = tmp_path / "other.onnx"
    onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    with pytest.raises(InputError, match="not a p2ag YOLACT model"):
        YolactOnnxSegmenter(path)


def test_checkpoint_errors(tmp_path):
    from p2ag.segmentation.yolact.export import load_checkpoint

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"nope")
    with pytest.raises(InputError, match="bad.pt: not a YOLACT checkpoint"):
        load_checkpoint(bad)
