"""Export a trained YOLACT checkpoint to ONNX, with the metadata the runtime needs.

The graph takes ``image`` float32 (1, 3, S, S), RGB 0..255, and returns ``loc``, ``conf``
(softmax), ``coef`` and ``proto`` (see :mod:`p2ag.segmentation.yolact.model`). The runtime's
settings (config, input size, class names, mean/std, score threshold) are stored as JSON in the
model's ``metadata_props`` under the key ``p2ag.yolact``. Large weights can be stored as float16
with a Cast node in front (half the file size; onnxruntime folds the Cast when it loads the
model, so inference still runs in float32).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError

from p2ag.segmentation.yolact.config import METADATA_KEY  # noqa: E402
OUTPUT_NAMES = ["loc", "conf", "coef", "proto"]


def load_checkpoint(path: str | Path, device: str = "cpu"):
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.model import Yolact
    from p2ag.segmentation.yolact.train import read_checkpoint

    ck = read_checkpoint(path, device)
    try:
        cfg = YolactConfig.from_dict(ck["config"])
        model = Yolact(cfg)
        model.load_state_dict(ck["model"])
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure means: not one of our checkpoints
        raise InputError(f"not a YOLACT checkpoint ({type(exc).__name__})", path) from None
    return model.eval(), cfg, ck


def _weights_to_fp16(model_proto: Any, min_elements: int = 1024) -> None:
    import onnx
    from onnx import helper, numpy_helper

    graph = model_proto.graph
    new_inits, casts = [], []
    for init in list(graph.initializer):
        if init.data_type != onnx.TensorProto.FLOAT:
            continue
        arr = numpy_helper.to_array(init)
        if arr.size < min_elements or np.abs(arr).max(initial=0) > 6e4:
            continue
        half = numpy_helper.from_array(arr.astype(np.float16), init.name + "__fp16")
        new_inits.append((init, half))
        casts.append(helper.make_node("Cast", [init.name + "__fp16"], [init.name], to=onnx.TensorProto.FLOAT,
                                      name=init.name + "__cast"))
    for old, half in new_inits:
        graph.initializer.remove(old)
        graph.initializer.append(half)
    for i, node in enumerate(casts):
        graph.node.insert(i, node)


def set_metadata(model_proto: Any, meta: dict[str, Any]) -> None:
    """Replace the model's metadata with the one p2ag entry (JSON) that the runtime reads."""
    del model_proto.metadata_props[:]
    entry = model_proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(meta)


def export_onnx(checkpoint: str | Path, out: str | Path, score_threshold: float = 0.3, fp16_weights: bool = True,
                extra_metadata: dict[str, Any] | None = None, opset: int = 17) -> Path:
    """Write the ONNX model of ``checkpoint`` to ``out`` (atomically)."""
    import onnx
    import torch

    from p2ag.io.atomic import atomic_path
    from p2ag.segmentation.yolact.config import input_normalisation

    model, cfg, ck = load_checkpoint(checkpoint)
    mean_rgb, std_rgb = input_normalisation(cfg.backbone)
    dummy = torch.rand(1, 3, cfg.size, cfg.size) * 255
    out = Path(out)
    with atomic_path(out) as tmp:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(model, (dummy,), str(tmp), input_names=["image"], output_names=OUTPUT_NAMES,
                              opset_version=opset, dynamo=False, do_constant_folding=True)
        mp = onnx.load(str(tmp))
        if fp16_weights:
            _weights_to_fp16(mp)
        meta = {
            "config": cfg.to_dict(),
            "input_size": cfg.size,
            "class_names": cfg.class_names,
            "mean_rgb": list(mean_rgb),
            "std_rgb": list(std_rgb),
            "normalised_in_graph": True,
            "score_threshold": score_threshold,
            "nms_iou": 0.5,
            "mask_threshold": 0.5,
            "trained": {"iterations": ck.get("state", {}).get("iter"),
                        "minutes": round(ck.get("state", {}).get("elapsed", 0.0) / 60, 1)},
            "initial_weights": ck.get("initial_weights"),
            **(extra_metadata or {}),
        }
        set_metadata(mp, meta)
        onnx.checker.check_model(mp)
        onnx.save(mp, str(tmp))
    return out


def main(argv: list[str] | None = None) -> None:
    """``python -m p2ag.segmentation.yolact.export CHECKPOINT OUT.onnx [--score-threshold T] [--fp32]``."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(description="Export a YOLACT checkpoint (best.pt / last.pt) to ONNX with runtime metadata.")
    ap.add_argument("checkpoint", help="checkpoint written by `p2ag train segmenter`")
    ap.add_argument("out", help="ONNX file to write")
    ap.add_argument("--score-threshold", type=float, default=0.3, help="default score threshold of the runtime")
    ap.add_argument("--fp32", action="store_true", help="store weights as float32 (default: float16 storage, float32 compute)")
    ap.add_argument("--metadata", default=None, help="JSON file of extra metadata to store (e.g. training data, metrics)")
    args = ap.parse_args(argv)
    try:
        extra = json.loads(Path(args.metadata).read_text()) if args.metadata else None
        p = export_onnx(args.checkpoint, args.out, args.score_threshold, fp16_weights=not args.fp32, extra_metadata=extra)
    except InputError as exc:
        sys.stderr.write(f"export: error: {exc}\n")
        sys.exit(2)
    print(f"wrote {p} ({p.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
