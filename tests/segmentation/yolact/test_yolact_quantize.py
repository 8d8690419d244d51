"""int8 quantization helpers and the default segmenter choice (``auto``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from p2ag.errors import InputError


def _graph():
    """x -> a (shared) -> b -> out1;  a -> c -> d -> out2."""
    from onnx import TensorProto, helper

    nodes = [helper.make_node("Relu", ["x"], ["ta"], name="a"), helper.make_node("Relu", ["ta"], ["out1"], name="b"),
             helper.make_node("Relu", ["ta"], ["tc"], name="c"), helper.make_node("Relu", ["tc"], ["out2"], name="d")]
    vi = lambda n: helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 4])  # noqa: E731
    return helper.make_graph(nodes, "g", [vi("x")], [vi("out1"), vi("out2")])


def test_exclusive_nodes_are_those_that_serve_only_the_named_outputs():
    from p2ag.segmentation.yolact.quantize import exclusive_nodes

    g = _graph()
    assert exclusive_nodes(g, ["out2"]) == ["c", "d"]
    assert exclusive_nodes(g, ["out1"]) == ["b"]
    assert exclusive_nodes(g, ["out1", "out2"]) == ["a", "b", "c", "d"]
    assert exclusive_nodes(g, []) == []
    with pytest.raises(InputError, match="no output named proto"):
        exclusive_nodes(g, ["proto"])


def test_auto_is_the_shipped_int8_model_then_float_then_classical(monkeypatch, tmp_path):
    import p2ag.segmentation.yolact.runtime as runtime
    from p2ag.pipeline import resolve_segmenter_name

    monkeypatch.setattr(runtime, "DEFAULT_INT8_MODEL", tmp_path / "int8.onnx")
    monkeypatch.setattr(runtime, "DEFAULT_MODEL", tmp_path / "float.onnx")
    assert resolve_segmenter_name("auto") == "classical"
    (tmp_path / "float.onnx").write_bytes(b"x")
    assert resolve_segmenter_name("auto") == "yolact"
    (tmp_path / "int8.onnx").write_bytes(b"x")
    assert resolve_segmenter_name("auto") == "yolact-int8"
    assert resolve_segmenter_name("auto", Path("mine.onnx")) == "yolact"  # a given model file is the float runtime's
    assert resolve_segmenter_name("yolact") == "yolact" and resolve_segmenter_name("classical") == "classical"


def test_the_simulated_robot_keeps_the_float_segmenter_its_pick_model_was_fitted_on():
    from p2ag.segmentation.yolact.runtime import DEFAULT_MODEL
    from p2ag.sim.config import CAMERA_SEGMENTER, sim_pipeline

    if not DEFAULT_MODEL.is_file():
        pytest.skip("no shipped float YOLACT")
    pipe = sim_pipeline(threads=1)
    assert CAMERA_SEGMENTER == "yolact" and pipe.segmenter.name == "yolact"
    assert Path(pipe.segmenter.path) == DEFAULT_MODEL and "quantization" not in pipe.segmenter.meta
    assert "yolact +" in pipe.description  # the reports say which file perceived
