"""YOLACT inference without torch: onnxruntime for the network, numpy for Fast NMS and masks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError
from p2ag.io.jsonfile import check_regular_file, loads_strict
from p2ag.models import shipped_path
from p2ag.types import Instances

DEFAULT_MODEL = shipped_path("yolact_tomato.onnx")
# int8 (QDQ) static quantization of DEFAULT_MODEL (p2ag.segmentation.yolact.quantize): `--segmenter yolact-int8`
DEFAULT_INT8_MODEL = shipped_path("yolact_tomato_int8.onnx")
#: Mask re-scoring (p2ag.segmentation.yolact.postprocess): score = class probability x maskness ** this.
#: Chosen on Laboro val (the tuning split): mask AP 0.480 -> 0.502 with the int8 file (exponents 0.5, 1, 2,
#: 4: 0.497, 0.500, 0.502, 0.503; AP50 best at 2); simulated plants never tuned on: 0.644 -> 0.687
#: (docs/RESULTS.md, "Segmentation: mask re-scoring (YOLACT)").
MASK_RESCORE = 2.0
from p2ag.segmentation.yolact.config import METADATA_KEY  # noqa: E402


def default_model_path() -> Path:
    return DEFAULT_MODEL


class YolactOnnxSegmenter:
    """The YOLACT segmenter on onnxruntime.

    ``model_path`` None means the shipped default (src/p2ag/models/yolact_tomato.onnx). ``threads`` sets
    onnxruntime's intra-op threads (None: its default). ``score_threshold`` None takes the one
    stored in the model; lower it (e.g. 0.05) to compute AP. ``mask_rescore`` (default
    :data:`MASK_RESCORE`; 0 = off) multiplies each score by its mask's maskness to that power; the
    threshold still applies to the class probability. ``purple_balance`` corrects the network's input
    under purple LED grow light towards the training photos' light (:func:`p2ag.colour.balance_purple_scene`;
    photos under other light pass untouched).
    """

    name = "yolact"

    def __init__(self, model_path: str | Path | None = None, threads: int | None = None,
                 score_threshold: float | None = None, mask_rescore: float = MASK_RESCORE, purple_balance: bool = True):
        import onnxruntime as ort

        from p2ag.segmentation.yolact.boxes import make_anchors
        from p2ag.segmentation.yolact.config import YolactConfig

        path = Path(model_path) if model_path is not None else DEFAULT_MODEL
        hint = " (the shipped default model is missing: train one, or use the classical segmenter)" if model_path is None else ""
        check_regular_file(path, f"model file not found{hint}", "model")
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
            self.meta: dict[str, Any] = loads_strict(meta_map[METADATA_KEY])
            self.cfg = YolactConfig.from_dict(self.meta["config"])
        except InputError as exc:
            raise InputError(f"corrupt YOLACT metadata ({exc.fault})", path) from None
        except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
            raise InputError(f"corrupt YOLACT metadata ({type(exc).__name__}: {exc})", path) from None
        self.path = path
        self.size = self.cfg.size
        self.class_names = list(self.cfg.class_names)
        self.anchors = make_anchors(self.cfg)
        if not isinstance(self.meta, dict):
            raise InputError("corrupt YOLACT metadata (not a JSON object)", path)
        thresholds = {}
        for key, default in (("score_threshold", 0.3), ("nms_iou", 0.5), ("mask_threshold", 0.5)):
            value = self.meta.get(key, default)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
                raise InputError(f"corrupt YOLACT metadata: '{key}' must be a number in [0, 1], got {value!r}", path)
            thresholds[key] = float(value)
        self.score_threshold = thresholds["score_threshold"] if score_threshold is None else float(score_threshold)
        self.nms_iou = thresholds["nms_iou"]
        self.mask_threshold = thresholds["mask_threshold"]
        if isinstance(mask_rescore, bool) or not isinstance(mask_rescore, (int, float)) or not 0.0 <= mask_rescore <= 16.0:
            raise InputError(f"mask_rescore must be a number in [0, 16], got {mask_rescore!r}")
        self.mask_rescore = float(mask_rescore)
        self.purple_balance = bool(purple_balance)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        if list(inp.shape[1:]) != [3, self.size, self.size]:
            raise InputError(f"model input is {inp.shape}, metadata says {self.size} px", path)
        if self.anchors.shape[0] != self.session.get_outputs()[0].shape[1]:
            raise InputError("model outputs do not match its metadata (anchor count)", path)

    def raw(self, rgb: np.ndarray) -> tuple[np.ndarray, ...]:
        """The network's outputs (loc, conf, coef, proto) for one image, batch axis removed."""
        from p2ag.segmentation.yolact.postprocess import preprocess

        outs = self.session.run(None, {self.input_name: preprocess(rgb, self.size, self.purple_balance)})
        return tuple(o[0] for o in outs)

    def segment(self, rgb: np.ndarray) -> Instances:
        from p2ag.segmentation.yolact.postprocess import postprocess

        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"image must be RGB uint8 (H, W, 3), got {rgb.dtype} {rgb.shape}")
        loc, conf, coef, proto = self.raw(rgb)
        return postprocess(loc, conf, coef, proto, self.anchors, rgb.shape[0], rgb.shape[1], self.score_threshold,
                           self.nms_iou, max_detections=100, mask_threshold=self.mask_threshold,
                           mask_rescore=self.mask_rescore)
