"""Training loop of YOLACT: AdamW, warm-up then cosine schedule (by iterations or by a time
budget), checkpoints every few minutes with resume, validation mask AP as it trains."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import atomic_path
from p2ag.segmentation.yolact.config import YolactConfig
from p2ag.segmentation.yolact.data import (BASIC_AUGMENT, AugmentOptions, DatasetSpec, TrainDataset, collate, load_samples,
                                            read_coco, read_rgb)


@dataclass
class TrainOptions:
    train: list[DatasetSpec]
    val: DatasetSpec | None
    out: Path
    backbone: str = "slim"
    pretrained: bool = False  # start the backbone from the ImageNet weights of an installed package
    size: int = 384
    classes: list[str] = field(default_factory=lambda: ["tomato"])
    batch: int = 8
    lr: float = 2e-3
    weight_decay: float = 5e-4
    iters: int = 20000
    minutes: float | None = None  # time budget: the schedule ends when it is spent
    warmup: int = 300
    seed: int = 0
    threads: int = 2
    resume: bool = False
    init: Path | None = None  # start from these weights (a checkpoint or an exported .onnx), not a resume
    checkpoint_minutes: float = 4.0
    eval_minutes: float = 10.0
    max_val_images: int | None = None
    cache_side: int = 640
    workers: int = 1
    device: str | None = None
    repeat: list[int] | None = None  # how many times each train spec is repeated per epoch
    augment: AugmentOptions = BASIC_AUGMENT
    freeze_blocks: int = -1  # efficientnet: freeze the stem and this many blocks (-1: 3 with --pretrained, else 0)
    frozen_bn: bool = False  # efficientnet: every backbone BatchNorm keeps its statistics (eval mode)
    calibration_images: int = 32  # --init from ONNX: images to measure the BatchNorm statistics on


def recorded_initial_weights(path: str | Path) -> str | None:
    """The ``initial_weights`` that a checkpoint or an exported ``.onnx`` model records (what its own training
    started from), or None when it records none; InputError when the file is neither."""
    path = Path(path)
    if path.suffix.lower() == ".onnx":
        from p2ag.segmentation.yolact.config import METADATA_KEY
        from p2ag.segmentation.yolact.from_onnx import onnx_metadata

        return onnx_metadata(path).get(METADATA_KEY, {}).get("initial_weights")
    return read_checkpoint(path).get("initial_weights")


def describe_initial_weights(backbone: str, pretrained: bool, init: str | Path | None) -> str | None:
    """What a run starts from, for its checkpoints and the exported model's metadata: the pretrained
    backbone's package and file (``--pretrained``), or ``checkpoint PATH`` for ``--init PATH`` followed by what
    that model was trained from, so that a later stage still names the package whose weights it started
    from (and its licence, which the package's description carries); None from scratch."""
    if pretrained:
        from p2ag.segmentation.yolact.pretrained import describe_weights

        return describe_weights(backbone)
    if init is None:
        return None
    before = recorded_initial_weights(init)
    return f"checkpoint {init}" + (f" (trained from: {before})" if before else "")


def read_checkpoint(path: str | Path, device: str = "cpu") -> dict[str, Any]:
    """A checkpoint written by :func:`train` (``last.pt`` / ``best.pt``): a dict with at least
    ``config`` and ``model``. Anything else is an InputError naming the file."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise InputError("checkpoint not found", path)
    try:
        ck = torch.load(path, map_location=device, weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any failure means: not one of our checkpoints
        raise InputError(f"not a YOLACT checkpoint ({type(exc).__name__})", path) from None
    if not isinstance(ck, dict) or not isinstance(ck.get("model"), dict) or not isinstance(ck.get("config"), dict):
        raise InputError("not a YOLACT checkpoint (no model weights and config)", path)
    return ck


def load_matching_weights(model: Any, state: dict[str, Any]) -> tuple[int, list[str]]:
    """Copy into ``model`` every tensor of ``state`` whose name and shape match (fine-tuning from a
    checkpoint with another head, e.g. the one-class model into the four ripeness classes).
    Returns the number of tensors copied and the names of the model's tensors left as they were."""
    own = model.state_dict()
    keep = {k: v for k, v in state.items() if k in own and tuple(own[k].shape) == tuple(v.shape)}
    if not keep:
        raise InputError("checkpoint shares no weights with this model (another backbone or size of heads?)", option="init")
    model.load_state_dict(keep, strict=False)
    return len(keep), [k for k in own if k not in keep]


class TorchSegmenter:
    """A training-time segmenter: the torch model plus the numpy post-processing of the runtime."""

    name = "yolact-torch"

    def __init__(self, model: Any, cfg: YolactConfig, device: str = "cpu", score_threshold: float = 0.05):
        from p2ag.segmentation.yolact.boxes import make_anchors

        self.model, self.cfg, self.device = model, cfg, device
        self.anchors = make_anchors(cfg)
        self.score_threshold = score_threshold

    def segment(self, rgb: np.ndarray):
        import torch

        from p2ag.segmentation.yolact.postprocess import postprocess, preprocess

        x = torch.from_numpy(preprocess(rgb, self.cfg.size)).to(self.device)
        with torch.no_grad():
            loc, conf, coef, proto = (t[0].float().cpu().numpy() for t in self.model(x))
        return postprocess(loc, conf, coef, proto, self.anchors, rgb.shape[0], rgb.shape[1], self.score_threshold)


def load_val(spec: DatasetSpec, max_images: int | None = None) -> tuple[dict, list[Any], dict[Any, np.ndarray]]:
    from p2ag.io.splits import laboro_split

    gt = read_coco(spec.annotations)
    ids, images = [], {}
    for im in gt["images"]:
        if spec.split and laboro_split(im["file_name"]) != spec.split:
            continue
        ids.append(im["id"])
        images[im["id"]] = read_rgb(spec.images / im["file_name"])
        if max_images and len(ids) >= max_images:
            break
    return gt, ids, images


def validate(segmenter: Any, gt: dict, ids: list[Any], images: dict[Any, np.ndarray]) -> dict[str, float | None]:
    from p2ag.metrics.coco import coco_ap

    preds = {i: segmenter.segment(images[i]) for i in ids}
    return coco_ap(gt, preds, ids)


def _rebuild_optimiser(optim: Any, model: Any, opt: TrainOptions, resume_from: Path | None, device: str) -> Any:
    """AdamW over the trainable parameters only (after freezing), resumed state included."""
    import torch

    new = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=opt.lr, weight_decay=opt.weight_decay)
    if resume_from is not None:
        new.load_state_dict(read_checkpoint(resume_from, device)["optim"])
    return new


def _lr_at(opt: TrainOptions, it: int, elapsed: float) -> float:
    if it < opt.warmup:
        return opt.lr * (0.1 + 0.9 * it / opt.warmup)
    prog = (it - opt.warmup) / max(1, opt.iters - opt.warmup)
    if opt.minutes:
        prog = max(prog, elapsed / (60.0 * opt.minutes))
    prog = min(1.0, prog)
    return opt.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * prog)))


def _done(opt: TrainOptions, it: int, elapsed: float) -> bool:
    return it >= opt.iters or (opt.minutes is not None and elapsed >= 60.0 * opt.minutes)


def train(opt: TrainOptions) -> Path:
    """Train; returns the path of the best (or last) checkpoint. Logs to OUT/log.jsonl."""
    if opt.pretrained and opt.init is not None and not opt.resume:
        raise InputError("give `pretrained` or `init`, not both", mentions=("pretrained", "init"))
    if opt.pretrained and not (opt.resume and (Path(opt.out) / "last.pt").exists()):
        from p2ag.segmentation.yolact.pretrained import pretrained_file

        pretrained_file(opt.backbone)  # fail at once (one line naming the package) before any work
    import torch
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from p2ag.segmentation.yolact.loss import yolact_loss
    from p2ag.segmentation.yolact.model import Yolact, count_parameters

    console = Console(markup=False)  # log lines name paths: never parse them as markup
    torch.set_num_threads(opt.threads)
    import cv2

    cv2.setNumThreads(opt.threads)
    torch.manual_seed(opt.seed)
    device = opt.device or ("cuda" if torch.cuda.is_available() else "cpu")
    out = Path(opt.out)
    init_ck = None
    if opt.init is not None and not opt.resume:
        if Path(opt.init).suffix.lower() == ".onnx":
            from p2ag.segmentation.yolact.from_onnx import read_onnx_weights

            init_cfg, init_state = read_onnx_weights(opt.init)
            init_ck = {"config": init_cfg, "model": init_state, "onnx": True}
        else:
            init_ck = read_checkpoint(opt.init, device)
    out.mkdir(parents=True, exist_ok=True)
    last_path, best_path = out / "last.pt", out / "best.pt"

    cfg = YolactConfig(backbone=opt.backbone, size=opt.size, class_names=list(opt.classes))
    model = Yolact(cfg).to(device)
    optim = torch.optim.AdamW(model.parameters(), lr=opt.lr, weight_decay=opt.weight_decay)
    state = {"iter": 0, "elapsed": 0.0, "epoch": 0, "best_ap": -1.0}
    if opt.resume and last_path.exists():
        ck = read_checkpoint(last_path, device)
        cfg = YolactConfig.from_dict(ck["config"])
        model = Yolact(cfg).to(device)
        model.load_state_dict(ck["model"])
        optim = torch.optim.AdamW(model.parameters(), lr=opt.lr, weight_decay=opt.weight_decay)
        state = ck["state"]
        if not state.get("frozen"):  # a frozen run's optimiser is rebuilt below, after freezing
            optim.load_state_dict(ck["optim"])
        console.log(f"resumed from {last_path} at iteration {state['iter']} ({state['elapsed'] / 60:.1f} min)")
    elif opt.resume:
        console.log(f"no checkpoint at {last_path}: starting afresh")
    elif init_ck is not None:
        loaded, skipped = load_matching_weights(model, init_ck["model"])
        console.log(f"initialised from {opt.init}: {loaded} tensors loaded"
                    + (f", {len(skipped)} kept fresh (shape or name differs: {', '.join(skipped[:4])}"
                       f"{' ...' if len(skipped) > 4 else ''})" if skipped else ""))
    elif opt.pretrained:
        from p2ag.segmentation.yolact.pretrained import PRETRAINED, load_pretrained_backbone

        n = load_pretrained_backbone(model, cfg.backbone)
        console.log(f"backbone initialised from ImageNet weights: {n} tensors of {PRETRAINED[cfg.backbone][0]}")
    channels_last = cfg.backbone.startswith("efficientnet")  # depthwise convolutions run faster so on CPUs
    if opt.frozen_bn and not channels_last:
        raise InputError(f"`frozen_bn` works with the efficientnet backbones only, not '{cfg.backbone}'", mentions=("frozen_bn",))
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
        if state["iter"]:  # resumed: as the run began
            freeze = int(state.get("frozen", 0))
        else:
            freeze = opt.freeze_blocks if opt.freeze_blocks >= 0 else (3 if opt.pretrained else 0)
        state["frozen"] = freeze
        frozen_bn = bool(state.get("frozen_bn", False)) if state["iter"] else opt.frozen_bn
        state["frozen_bn"] = frozen_bn
        if frozen_bn:
            model.backbone.freeze_batchnorm()
            console.log("backbone BatchNorm statistics frozen (eval mode; scale and shift train)")
        if freeze:
            model.backbone.freeze(freeze)
            optim = _rebuild_optimiser(optim, model, opt, last_path if opt.resume and last_path.exists() else None, device)
            console.log(f"backbone stem and first {freeze} blocks frozen (BatchNorm in eval mode)")
    console.log(f"YOLACT {cfg.backbone} {cfg.size}px, classes {cfg.class_names}, {count_parameters(model) / 1e6:.2f} M parameters, device {device}")

    samples = []
    for k, spec in enumerate(opt.train):
        s = load_samples(spec, cfg.class_names, opt.cache_side)
        for smp in s:
            smp["source"] = k  # copy-paste takes fruit from the same data set
        rep = opt.repeat[k] if opt.repeat and k < len(opt.repeat) else 1
        console.log(f"train data {spec}: {len(s)} images, {sum(len(x['labels']) for x in s)} instances (x{rep})")
        samples += s * rep
    if not samples:
        raise InputError("no training images (check the dataset specs and their split)")
    ds = TrainDataset(samples, cfg, opt.seed, train=True, augment_options=opt.augment)
    console.log(f"augmentation: {opt.augment.to_dict()}")
    if init_ck is not None and init_ck.get("onnx"):
        from p2ag.segmentation.yolact.from_onnx import calibrate_batchnorm

        plain = TrainDataset(samples, cfg, opt.seed, train=False)
        pick = np.linspace(0, len(samples) - 1, min(len(samples), opt.calibration_images)).round().astype(int)
        batches = [torch.from_numpy(np.stack([plain[int(i)]["image"] for i in pick[j:j + opt.batch]])).to(device)
                   for j in range(0, len(pick), opt.batch)]
        n = calibrate_batchnorm(model, batches)
        model.train()
        console.log(f"BatchNorm statistics measured on {n} training images (the ONNX graph has them folded)")
    val = load_val(opt.val, opt.max_val_images) if opt.val is not None else None
    if val is not None:
        console.log(f"val data {opt.val}: {len(val[1])} images")

    initial_weights = describe_initial_weights(cfg.backbone, opt.pretrained, opt.init)

    def save(path: Path, extra: dict | None = None) -> None:
        with atomic_path(path) as tmp:
            torch.save({"config": cfg.to_dict(), "model": model.state_dict(), "optim": optim.state_dict(), "state": state,
                        "augment": opt.augment.to_dict(), "init": str(opt.init) if opt.init is not None else None,
                        "initial_weights": initial_weights,
                        **(extra or {})}, tmp)

    log_f = (out / "log.jsonl").open("a")

    def log(rec: dict) -> None:
        log_f.write(json.dumps(rec) + "\n")
        log_f.flush()

    def run_val() -> None:
        model.eval()
        m = validate(TorchSegmenter(model, cfg, device), *val)
        model.train()
        ap = m["mask_ap"] if m["mask_ap"] is not None else m["box_ap"]
        rec = {"iter": state["iter"], "elapsed_min": round(state["elapsed"] / 60, 2), "val": m}
        log(rec)
        console.log(f"val: iter {state['iter']}: mask AP {m['mask_ap']} AP50 {m['mask_ap50']} box AP50 {m['box_ap50']}")
        state.setdefault("val_history", []).append(rec)
        if ap is not None and ap > state["best_ap"]:
            state["best_ap"] = ap
            save(best_path, {"val": m})

    g = torch.Generator().manual_seed(opt.seed)
    t_start = time.time() - state["elapsed"]
    last_ck = last_ev = time.time()
    avg: dict[str, float] = {}
    model.train()
    with Progress(TextColumn("[bold]train"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TextColumn("{task.fields[losses]}"), TimeElapsedColumn(), console=console) as progress:
        task = progress.add_task("train", total=opt.iters, completed=state["iter"], losses="")
        while not _done(opt, state["iter"], state["elapsed"]):
            ds.epoch = state["epoch"]
            order = np.random.default_rng([opt.seed, state["epoch"]]).permutation(len(ds))
            sampler = [int(i) for i in order]
            loader = torch.utils.data.DataLoader(ds, batch_size=opt.batch, sampler=sampler, collate_fn=collate,
                                                 num_workers=opt.workers, drop_last=True,
                                                 persistent_workers=False)
            for batch in loader:
                if _done(opt, state["iter"], state["elapsed"]):
                    break
                lr = _lr_at(opt, state["iter"], state["elapsed"])
                for pg in optim.param_groups:
                    pg["lr"] = lr
                batch = {k: (v.to(device) if hasattr(v, "to") else [t.to(device) for t in v]) for k, v in batch.items()}
                images = batch["image"]
                if channels_last:
                    images = images.contiguous(memory_format=torch.channels_last)
                outs = model(images)
                losses = yolact_loss(outs, batch, g)
                optim.zero_grad(set_to_none=True)
                losses["total"].backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
                optim.step()
                state["iter"] += 1
                state["elapsed"] = time.time() - t_start
                for k, v in losses.items():
                    fv = float(v.detach())
                    avg[k] = 0.95 * avg.get(k, fv) + 0.05 * fv
                text = " ".join(f"{k} {v:.3f}" for k, v in avg.items()) + f" lr {lr:.1e}"
                progress.update(task, completed=state["iter"], losses=text)
                if state["iter"] % 50 == 0:
                    log({"iter": state["iter"], "elapsed_min": round(state["elapsed"] / 60, 2), "lr": lr,
                         **{k: round(v, 4) for k, v in avg.items()}})
                    console.log(f"iter {state['iter']} {state['elapsed'] / 60:.1f} min: {text}")
                now = time.time()
                if now - last_ck > 60 * opt.checkpoint_minutes:
                    save(last_path)
                    last_ck = now
                if val is not None and now - last_ev > 60 * opt.eval_minutes:
                    run_val()
                    last_ev = time.time()
            else:
                state["epoch"] += 1
    if val is not None:
        run_val()
    save(last_path)
    log_f.close()
    console.log(f"done: {state['iter']} iterations in {state['elapsed'] / 60:.1f} min; best val AP {state['best_ap']}")
    return best_path if best_path.exists() else last_path
