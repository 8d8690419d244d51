"""Instance segmentation of tomatoes: the interface, the classical baseline and YOLACT."""

from __future__ import annotations

from pathlib import Path

from p2ag.errors import InputError
from p2ag.segmentation.base import Segmenter

from p2ag.choices import SEGMENTERS


def make_segmenter(name: str, model_path: str | Path | None = None, threads: int | None = None,
                   class_scores: bool = False, purple_balance: bool = True) -> Segmenter:
    """Build a segmenter by name: ``classical``, ``yolact`` (ONNX model, default shipped in models/) or
    ``yolact-int8`` (the same network quantized to int8, shipped as models/yolact_tomato_int8.onnx).
    For YOLACT, ``class_scores`` keeps the class probability as the score (no mask re-scoring) and
    ``purple_balance`` corrects its input under purple LED light (:class:`YolactOnnxSegmenter`)."""
    if name == "classical":
        from p2ag.segmentation.classical import ClassicalSegmenter

        return ClassicalSegmenter()
    if name in ("yolact", "yolact-int8"):
        from p2ag.segmentation.yolact.runtime import DEFAULT_INT8_MODEL, MASK_RESCORE, YolactOnnxSegmenter

        if name == "yolact-int8" and model_path is None:
            model_path = DEFAULT_INT8_MODEL
        seg = YolactOnnxSegmenter(model_path, threads=threads, mask_rescore=0.0 if class_scores else MASK_RESCORE,
                                  purple_balance=purple_balance)
        seg.name = name  # what run.json and the reports name
        return seg
    raise InputError(f"unknown segmenter '{name}' (choose from: {', '.join(SEGMENTERS)})")


__all__ = ["Segmenter", "make_segmenter", "SEGMENTERS"]
