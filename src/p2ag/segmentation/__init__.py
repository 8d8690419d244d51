"""Instance segmentation of tomatoes: the interface, the classical baseline and YOLACT."""

from __future__ import annotations

from pathlib import Path

from p2ag.errors import InputError
from p2ag.segmentation.base import Segmenter

SEGMENTERS = ("yolact", "classical")


def make_segmenter(name: str, model_path: str | Path | None = None, threads: int | None = None) -> Segmenter:
    """Build a segmenter by name: ``classical`` or ``yolact`` (ONNX model, default shipped in models/)."""
    if name == "classical":
        from p2ag.segmentation.classical import ClassicalSegmenter

        return ClassicalSegmenter()
    if name == "yolact":
        from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

        return YolactOnnxSegmenter(model_path, threads=threads)
    raise InputError(f"unknown segmenter '{name}' (choose from: {', '.join(SEGMENTERS)})")


__all__ = ["Segmenter", "make_segmenter", "SEGMENTERS"]
