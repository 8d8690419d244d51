"""int8 static quantization of an exported YOLACT model with ONNX Runtime, calibrated on training photos.

    python -m p2ag.segmentation.yolact.quantize MODEL.onnx OUT.onnx \
        --calibration COCO_JSON:IMAGE_DIR[:train] [--images 32] [--method minmax|percentile|entropy]
        [--float-outputs proto,coef]

The float model is first pre-processed (``onnxruntime.quantization.quant_pre_process``: shape
inference and constant folding, which turns float16-stored weights back into float32 initialisers),
then quantized to QDQ form: weights int8 per output channel, activations uint8 with ranges measured
on the calibration photos, each pre-processed exactly as the runtime does (stretched to the input
size, RGB 0..255). The outputs (box offsets, softmax scores, tanh coefficients, prototypes) stay
float. ``--float-outputs`` keeps in float the layers that serve only the named outputs (``loc``, ``conf``,
``coef``, ``proto``: the nodes of which that output is the only consumer, found in the graph), e.g. the
protonet or the mask-coefficient convolutions, where int8 rounding shows in the masks' edges. The p2ag
metadata is copied over, with ``"quantization"`` added, so the result loads in
:class:`p2ag.segmentation.yolact.runtime.YolactOnnxSegmenter` like the float model. Calibrate on
training photos only (the ``:train`` split of laboro-tomato/train, extra-640): never on val.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError

METHODS = ("minmax", "percentile", "entropy")


def calibration_images(spec: str, count: int) -> list[np.ndarray]:
    """``count`` RGB photos of the COCO data set ``spec`` (``COCO_JSON:IMAGE_DIR[:train|:val]``), evenly spaced."""
    from p2ag.io.splits import laboro_split
    from p2ag.segmentation.yolact.data import parse_spec, read_coco, read_rgb

    ds = parse_spec(spec)
    gt = read_coco(ds.annotations)
    names = [im["file_name"] for im in gt["images"] if not ds.split or laboro_split(im["file_name"]) == ds.split]
    if not names:
        raise InputError(f"no calibration images in {spec}")
    pick = np.linspace(0, len(names) - 1, min(count, len(names))).round().astype(int)
    return [read_rgb(ds.images / names[i]) for i in sorted(set(pick.tolist()))]


OUTPUTS = ("loc", "conf", "coef", "proto")


def exclusive_nodes(graph: Any, outputs: tuple[str, ...] | list[str]) -> list[str]:
    """Names of the nodes of ``graph`` (an ``onnx.GraphProto``) whose results reach only the ``outputs``
    named (none of the graph's other outputs): the layers that serve only those heads."""
    producer = {t: n for n in graph.node for t in n.output}

    def ancestors(tensor: str) -> set[str]:
        seen: set[str] = set()
        stack = [tensor]
        while stack:
            node = producer.get(stack.pop())
            if node is None or node.name in seen:
                continue
            seen.add(node.name)
            stack.extend(node.input)
        return seen

    names = [o.name for o in graph.output]
    unknown = sorted(set(outputs) - set(names))
    if unknown:
        raise InputError(f"no output named {', '.join(unknown)} in the model (it has {', '.join(names)})")
    keep = set().union(*(ancestors(o) for o in outputs)) if outputs else set()
    rest = set().union(*(ancestors(o) for o in names if o not in outputs))
    return [n.name for n in graph.node if n.name in keep - rest]


def quantize_int8(model: str | Path, out: str | Path, images: list[np.ndarray], method: str = "minmax",
                  per_channel: bool = True, float_outputs: tuple[str, ...] = ()) -> Path:
    """Write the int8 (QDQ) version of the YOLACT ONNX ``model`` to ``out``, calibrated on ``images``;
    the layers that serve only the ``float_outputs`` heads stay float (:func:`exclusive_nodes`)."""
    import onnx
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType,
                                          quant_pre_process, quantize_static)

    from p2ag.io.atomic import atomic_path
    from p2ag.segmentation.yolact.export import set_metadata
    from p2ag.segmentation.yolact.postprocess import preprocess
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    if method not in METHODS:
        raise InputError(f"calibration method must be one of {', '.join(METHODS)}, got '{method}'")
    if not images:
        raise InputError("no calibration images")
    seg = YolactOnnxSegmenter(model, threads=1)  # checks the file and its metadata
    size, input_name = seg.size, seg.input_name

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.it = iter(images)

        def get_next(self) -> dict[str, np.ndarray] | None:
            rgb = next(self.it, None)
            return None if rgb is None else {input_name: preprocess(rgb, size)}

    calib = {"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile,
             "entropy": CalibrationMethod.Entropy}[method]
    out = Path(out)
    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(model), str(pre), skip_symbolic_shape=True)
        excluded = exclusive_nodes(onnx.load(str(pre)).graph, tuple(float_outputs))
        with atomic_path(out) as dst:
            quantize_static(str(pre), str(dst), Reader(), quant_format=QuantFormat.QDQ, per_channel=per_channel,
                            nodes_to_exclude=excluded,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, calibrate_method=calib,
                            extra_options={"CalibMovingAverage": method == "minmax"} if method == "minmax" else None)
            mp = onnx.load(str(dst))
            meta: dict[str, Any] = dict(seg.meta)
            meta["quantization"] = {"format": "QDQ", "weights": "int8 per channel" if per_channel else "int8",
                                    "activations": "uint8", "calibration": method, "calibration_images": len(images),
                                    "from": Path(model).name}
            if float_outputs:
                meta["quantization"]["float_outputs"] = list(float_outputs)
            set_metadata(mp, meta)
            onnx.save(mp, str(dst))
    return out


def main(argv: list[str] | None = None) -> None:
    import argparse
    import sys

    ap = argparse.ArgumentParser(description="int8 static quantization of a YOLACT ONNX model (ONNX Runtime, QDQ).")
    ap.add_argument("model", help="float YOLACT ONNX model (from p2ag.segmentation.yolact.export)")
    ap.add_argument("out", help="int8 ONNX model to write")
    ap.add_argument("--calibration", action="append", required=True,
                    help="COCO_JSON:IMAGE_DIR[:train] of training photos (repeatable)")
    ap.add_argument("--images", type=int, default=32, help="calibration photos in all, spread over the sets")
    ap.add_argument("--method", default="minmax", choices=METHODS, help="how activation ranges are chosen")
    ap.add_argument("--float-outputs", default="",
                    help="comma-separated heads whose own layers stay float: " + ", ".join(OUTPUTS) + " (default: none)")
    args = ap.parse_args(argv)
    try:
        per = max(1, args.images // len(args.calibration))
        imgs = [im for spec in args.calibration for im in calibration_images(spec, per)]
        heads = tuple(h for h in args.float_outputs.split(",") if h)
        p = quantize_int8(args.model, args.out, imgs, args.method, float_outputs=heads)
    except InputError as exc:
        sys.stderr.write(f"quantize: error: {exc}\n")
        sys.exit(2)
    print(f"wrote {p} ({p.stat().st_size / 1e6:.1f} MB, calibrated on {len(imgs)} photos, {args.method})")


if __name__ == "__main__":
    main()
