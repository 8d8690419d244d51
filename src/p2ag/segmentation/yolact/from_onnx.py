"""Torch weights from an exported YOLACT ONNX model (``p2ag train segmenter --init model.onnx``).

The export (:mod:`p2ag.segmentation.yolact.export`) folds every BatchNorm into the convolution in
front of it, renames those convolutions' weights (``onnx::Conv_NNN``) and may store large weights
as float16 behind a Cast. So the torch state is rebuilt by execution order: the graph's Conv nodes
run in the same order as the model's ``nn.Conv2d`` modules in eval mode (checked by shape, and by
name wherever the export kept the torch name). A convolution with a folded BatchNorm gets the
folded weight, and its BatchNorm the identity (weight 1, running mean 0, running variance
1 - eps) with the folded bias: in eval mode the torch model computes what the ONNX graph does.

For training, :func:`calibrate_batchnorm` then measures each BatchNorm's input statistics on a
few images and rewrites (running mean, running variance, weight, bias) so that eval mode is
unchanged while train mode (batch statistics) starts close to it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from p2ag.errors import InputError


def onnx_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata of the ONNX model at ``path`` (key -> value, a JSON value parsed where it is one);
    InputError when the file is not an ONNX model."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise InputError("model file not found", path)
    try:
        mp = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # noqa: BLE001 - onnx raises several types for bad files
        raise InputError(f"not a valid ONNX model ({type(exc).__name__})", path) from None
    out: dict[str, Any] = {}
    for p in mp.metadata_props:
        try:
            out[p.key] = json.loads(p.value)
        except ValueError:
            out[p.key] = p.value
    return out


def read_onnx_weights(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(config dict, torch state dict) of the YOLACT ONNX model at ``path``; InputError if it is not one.
    The state holds every tensor of the eval-mode model (all but the training-only semantic head)."""
    import onnx
    import torch
    from onnx import numpy_helper

    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.config import METADATA_KEY
    from p2ag.segmentation.yolact.model import Yolact

    path = Path(path)
    if not path.is_file():
        raise InputError("model file not found", path)
    try:
        mp = onnx.load(str(path))
    except Exception as exc:  # noqa: BLE001 - onnx raises several types for bad files
        raise InputError(f"not a valid ONNX model ({type(exc).__name__})", path) from None
    meta = {p.key: p.value for p in mp.metadata_props}
    if METADATA_KEY not in meta:
        raise InputError(f"not a p2ag YOLACT model (no '{METADATA_KEY}' metadata)", path)
    try:
        cfg_dict = json.loads(meta[METADATA_KEY])["config"]
        cfg = YolactConfig.from_dict(cfg_dict)
    except (ValueError, KeyError, TypeError, InputError) as exc:
        raise InputError(f"corrupt YOLACT metadata ({exc})", path) from None

    inits: dict[str, np.ndarray] = {}
    for t in mp.graph.initializer:
        arr = numpy_helper.to_array(t)
        inits[t.name[:-len("__fp16")] if t.name.endswith("__fp16") else t.name] = arr.astype(np.float32)
    convs = [n for n in mp.graph.node if n.op_type == "Conv"]

    model = Yolact(cfg).eval()
    order: list[str] = []
    names = {m: n for n, m in model.named_modules()}
    hooks = [m.register_forward_hook(lambda mod, _i, _o: order.append(names[mod]))
             for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    with torch.no_grad():
        model(torch.zeros(1, 3, cfg.size, cfg.size))
    for h in hooks:
        h.remove()
    if len(order) != len(convs):
        raise InputError(f"ONNX graph has {len(convs)} convolutions, the {cfg.backbone} model {len(order)}", path)

    modules = dict(model.named_modules())
    following_bn = {}  # conv name -> the BatchNorm registered right after it
    seq = list(model.named_modules())
    for (n, m), (n2, m2) in zip(seq, seq[1:]):
        if isinstance(m, torch.nn.Conv2d) and isinstance(m2, torch.nn.BatchNorm2d):
            following_bn[n] = n2
    state: dict[str, Any] = {}  # only what the graph holds (not e.g. the training-only semantic head)
    for name, node in zip(order, convs):
        conv = modules[name]
        try:
            w = inits[node.input[1]]
            b = inits[node.input[2]] if len(node.input) > 2 and node.input[2] else None
        except KeyError:
            raise InputError(f"ONNX convolution {node.name} has no stored weights", path) from None
        if tuple(w.shape) != tuple(conv.weight.shape):
            raise InputError(f"ONNX weights {node.input[1]} {w.shape} do not fit {name} {tuple(conv.weight.shape)}", path)
        if not node.input[1].startswith("onnx::") and node.input[1] != f"{name}.weight":
            raise InputError(f"ONNX convolution order differs from the model ({node.input[1]} at {name})", path)
        state[f"{name}.weight"] = torch.from_numpy(w)
        bias = torch.from_numpy(b) if b is not None else torch.zeros(w.shape[0])
        if conv.bias is not None:
            state[f"{name}.bias"] = bias
        elif name in following_bn:
            bn_name = following_bn[name]
            bn = modules[bn_name]
            state[f"{bn_name}.num_batches_tracked"] = torch.zeros((), dtype=torch.long)
            state[f"{bn_name}.weight"] = torch.ones_like(bn.weight)
            state[f"{bn_name}.bias"] = bias
            state[f"{bn_name}.running_mean"] = torch.zeros_like(bn.running_mean)
            state[f"{bn_name}.running_var"] = torch.full_like(bn.running_var, 1.0 - bn.eps)
        elif b is not None and np.abs(b).max() > 0:
            raise InputError(f"ONNX convolution {node.name} has a bias that {name} cannot hold", path)
    return cfg_dict, state


def calibrate_batchnorm(model: Any, batches: Iterable[Any]) -> int:
    """Measure each BatchNorm's input mean and variance on ``batches`` (float tensors (B, 3, S, S))
    and set its statistics to them, with weight and bias changed so that eval mode computes the
    same as before. Returns the number of images seen. The model is left in eval mode."""
    import torch

    bns = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    sums: dict[Any, list] = {m: [0.0, 0.0, 0] for m in bns}

    def hook(mod, inp):
        x = inp[0].detach().double()
        n = x.shape[0] * x.shape[2] * x.shape[3]
        acc = sums[mod]
        acc[0] = acc[0] + x.sum((0, 2, 3))
        acc[1] = acc[1] + (x * x).sum((0, 2, 3))
        acc[2] += n

    hooks = [m.register_forward_pre_hook(hook) for m in bns]
    model.eval()
    seen = 0
    with torch.no_grad():
        for x in batches:
            model(x)
            seen += int(x.shape[0])
    for h in hooks:
        h.remove()
    if not seen:
        return 0
    with torch.no_grad():
        for m in bns:
            s1, s2, n = sums[m]
            mu = s1 / n
            var = (s2 / n - mu * mu).clamp_min(1e-6)
            # eval: y = w (x - m) / sqrt(v + eps) + b; keep y for every x with the new (m', v')
            scale = m.weight.double() / torch.sqrt(m.running_var.double() + m.eps)
            shift = m.bias.double() - m.running_mean.double() * scale
            std_new = torch.sqrt(var + m.eps)
            m.running_mean.copy_(mu)
            m.running_var.copy_(var)
            m.weight.copy_(scale * std_new)
            m.bias.copy_(shift + scale * mu)
    return seen
