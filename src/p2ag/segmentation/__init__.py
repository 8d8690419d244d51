"""Instance segmentation of tomatoes: the interface, the classical baseline and YOLACT."""

from __future__ import annotations

from pathlib import Path

from p2ag.errors import InputError
from p2ag.segmentation.base import Segmenter

from p2ag.choices import SEGMENTERS


def make_segmenter(name: str, model_path: str | Path | None = None, threads: int | None = None) -> Segmenter:
    """Build a segmenter by name: ``classical``, ``yolact`` (ONNX model, default shipped in models/) or
    ``yolact-int8`` (the same network quantized to int8, shipped as models/yolact_tomato_int8.onnx)."""
    if name == "classical":
        from p2ag.segmentation.classical import ClassicalSegmenter

        return ClassicalSegmenter()
    if name == "yolact":
        from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

        return YolactOnnxSegmenter(model_path, threads=threads)
    if name == "yolact-int8":
        from p2ag.segmentation.yolact.runtime import DEFAULT_INT8_MODEL, YolactOnnxSegmenter

        seg = YolactOnnxSegmenter(model_path if model_path is not None else DEFAULT_INT8_MODEL, threads=threads)
        seg.name = "yolact-int8"  # what run.json and the reports name
        return seg
    raise InputError(f"unknown segmenter '{name}' (choose from: {', '.join(SEGMENTERS)})")


__all__ = ["Segmenter", "make_segmenter", "SEGMENTERS"]
