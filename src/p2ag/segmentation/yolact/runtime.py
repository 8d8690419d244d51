"""YOLACT inference without torch: onnxruntime for the network, numpy for Fast NMS and masks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError
from p2ag.types import Instances

DEFAULT_MODEL = Path(__file__).resolve().parents[4] / "models" / "yolact_tomato.onnx"
METADATA_KEY = "p2ag.yolact"


def default_model_path() -> Path:
    return DEFAULT_MODEL


class YolactOnnxSegmenter:
    """The YOLACT segmenter on onnxruntime.

    ``model_path`` None means the shipped default (models/yolact_tomato.onnx). ``threads`` sets
    onnxruntime's intra-op threads (None: its default). ``score_threshold`` None takes the one
    stored in the model; lower it (e.g. 0.05) to compute AP.
    """

    name = "yolact"

    def __init__(self, model_path: str | Path | None = None, threads: int | None = None,
                 score_threshold: float | None = None):
        import onnxruntime as ort

        from p2ag.segmentation.yolact.boxes import make_anchors
        from p2ag.segmentation.yolact.config import YolactConfig

        path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        if not path.is_file():
            hint = " (the shipped default model is missing: train one, or use --segmenter classical)" if model_path is None else ""
            raise InputError(f"model file not found{hint}", path)
        so = ort.SessionOptions()
        if threads is not None:
            if threads < 1:
                raise InputError(f"threads must be at least 1, got {threads}")
            so.intra_op_num_threads = int(threads)
            so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        try:
            self.session = ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises several types for bad files
            raise InputError(f"not a valid ONNX model ({type(exc).__name__})", path) from None
        meta_map = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in meta_map:
            raise InputError(f"not a p2ag YOLACT model (no '{METADATA_KEY}' metadata)", path)
        try:
            self.meta: dict[str, Any] = json.loads(meta_map[METADATA_KEY])
            self.cfg = YolactConfig.from_dict(self.meta["config"])
        except (ValueError, KeyError, TypeError, InputError) as exc:
            raise InputError(f"corrupt YOLACT metadata ({exc})", path) from None
        self.path = path
        self.size = self.cfg.size
        self.class_names = list(self.cfg.class_names)
        self.anchors = make_anchors(self.cfg)
        self.score_threshold = float(self.meta.get("score_threshold", 0.3) if score_threshold is None else score_threshold)
        self.nms_iou = float(self.meta.get("nms_iou", 0.5))
        self.mask_threshold = float(self.meta.get("mask_threshold", 0.5))
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        if list(inp.shape[1:]) != [3, self.size, self.size]:
            raise InputError(f"model input is {inp.shape}, metadata says {self.size} px", path)
        if self.anchors.shape[0] != self.session.get_outputs()[0].shape[1]:
            raise InputError("model outputs do not match its metadata (anchor count)", path)

    def raw(self, rgb: np.ndarray) -> tuple[np.ndarray, ...]:
        """The network's outputs (loc, conf, coef, proto) for one image, batch axis removed."""
        from p2ag.segmentation.yolact.postprocess import preprocess

        outs = self.session.run(None, {self.input_name: preprocess(rgb, self.size)})
        return tuple(o[0] for o in outs)

    def segment(self, rgb: np.ndarray) -> Instances:
        from p2ag.segmentation.yolact.postprocess import postprocess

        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"image must be RGB uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}")
        loc, conf, coef, proto = self.raw(rgb)
        return postprocess(loc, conf, coef, proto, self.anchors, rgb.shape[0], rgb.shape[1], self.score_threshold,
                           self.nms_iou, max_detections=100, mask_threshold=self.mask_threshold)
