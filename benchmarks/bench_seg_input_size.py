"""A trained YOLACT at a larger input than it was trained at (test time only): does it pay?

    .venv/bin/python benchmarks/bench_seg_input_size.py \
        --model slim=src/p2ag/models/yolact_tomato.onnx --model effl0=src/p2ag/models/yolact_effl0.onnx \
        [--sizes 384 448 512] [--threads 1] [--repeats 10]

Issue 18 asks to try 448 or 512 px "where the table says it pays". Training at a larger size costs
1.4-1.8x per iteration on these CPUs, so this script first asks the cheap question: the shipped
weights, rebuilt at each size (``read_onnx_weights`` into a ``YolactConfig`` of that ``size``; the
anchors scale with the size, so the same weights see the fruit larger in pixels), exported to ONNX
and scored on the Laboro **val** split (29 photos, the only tuning data) with the same scoring as
``p2ag eval segmentation --split val``, plus box AP50 on the eight plant-factory photos (LED light;
nothing was trained or tuned on them) and the network's forward time (onnxruntime, ``--threads``,
round-robin over every model and size, median of ``--repeats``). Writes out/bench_seg_input_size.json
and the "Segmentation: input size at test time (YOLACT)" section of docs/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_seg_backbones import plant_factory  # noqa: E402
from bench_seg_robustness import SHARED, parse_models  # noqa: E402
from bench_segmentation_models import load_avg, open_session, time_interleaved  # noqa: E402
from results_md import machine_line, update_section  # noqa: E402

OUT = ROOT / "out"
CACHE = OUT / "bench_seg_input_size.json"
SECTION = "Segmentation: input size at test time (YOLACT)"


def rebuild_at(model: Path, size: int, out: Path) -> Path:
    """``model``'s weights in a network of input ``size``, exported to ``out`` (ONNX)."""
    import torch

    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.export import export_onnx
    from p2ag.segmentation.yolact.from_onnx import read_onnx_weights
    from p2ag.segmentation.yolact.model import Yolact

    cfg_dict, state = read_onnx_weights(model)
    cfg_dict = {**cfg_dict, "size": size}
    full = Yolact(YolactConfig.from_dict(cfg_dict)).state_dict()
    missing = [k for k in full if k not in state and "semantic" not in k]
    if missing:
        raise SystemExit(f"{model}: weights missing after reading the ONNX graph: {missing[:3]}")
    full.update(state)
    ck = out.with_suffix(".pt")
    torch.save({"config": cfg_dict, "model": full, "state": {}}, ck)
    export_onnx(ck, out)
    ck.unlink()
    return out


def val_scores(path: Path, threads: int) -> dict:
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    d = SHARED / "laboro-tomato" / "train"
    with tempfile.TemporaryDirectory() as tmp:
        rep = evaluate_segmentation(d / "images", d / "annotations.json", Path(tmp) / "r.json", model=path, split="val",
                                    threads=threads, progress=False)
    a = rep["agnostic"]
    print(f"  {path.name}: val mask AP50 {a['mask_ap50']:.3f} AP {a['mask_ap']:.3f}", flush=True)
    return {"mask_ap50": a["mask_ap50"], "mask_ap": a["mask_ap"], "box_ap50": a["box_ap50"],
            "ms_per_image_runtime": rep["ms_per_image_runtime"]}


def render(cache: dict) -> str:
    rows = ["| model | input px | val mask AP50 | val mask AP | val box AP50 | plant-factory box AP50 | forward ms |",
            "|---|---|---|---|---|---|---|"]
    for r in cache["rows"]:
        pf = r["plant_factory"]["box_ap50"] if r.get("plant_factory") else None
        rows.append(f"| {r['name']} | {r['size']}{' (trained)' if r['trained_size'] else ''} | {r['mask_ap50']:.3f} | "
                    f"{r['mask_ap']:.3f} | {r['box_ap50']:.3f} | {'-' if pf is None else f'{pf:.3f}'} | {r['forward_ms']:.1f} |")
    return "\n".join([
        "`benchmarks/bench_seg_input_size.py " + " ".join(cache["argv"]) + "`",
        "",
        cache["machine"] + f" Load average {cache['load_before']}-{cache['load_after']} (a segmenter training and helpers "
        "shared the machine). Val = the Laboro val split (29 photos, the only tuning data); plant factory = the eight "
        "calibration photos under purple LED light (boxes only, nothing trained or tuned on them). Each model keeps its "
        f"trained weights; only the network's input size changes (forward: onnxruntime, {cache['threads']} thread(s), "
        "round-robin, median).",
        "",
        *rows,
        "",
        "Read: a test-time size change is not a retrained model. A rise in AP50 with a fall in AP means the larger "
        "input finds more fruit but draws their masks less tightly (the prototypes were learned at the trained scale); "
        "only training at that size can tell whether the larger input pays for its forward time.",
    ])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", required=True, help="NAME=PATH of a YOLACT ONNX model (repeatable)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[384, 448, 512], help="input sizes to try (px)")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime threads for scoring and timing")
    ap.add_argument("--repeats", type=int, default=10, help="timed forward passes per model and size")
    args = ap.parse_args()
    models = parse_models(args.model)
    OUT.mkdir(exist_ok=True)
    load_before = load_avg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for name, path in models.items():
            import onnxruntime as ort

            meta_size = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_inputs()[0].shape[-1]
            for size in args.sizes:
                f = path if size == meta_size else rebuild_at(path, size, Path(tmp) / f"{name}_{size}.onnx")
                print(f"{name} at {size} px", flush=True)
                row = {"name": name, "model": str(path), "size": size, "trained_size": size == meta_size,
                       **val_scores(f, args.threads), "plant_factory": plant_factory(f, args.threads)}
                rows.append(row)
                files.append(f)
        sessions = [open_session(f, (1, 3, r["size"], r["size"]), args.threads) for f, r in zip(files, rows)]
        for r, (median, _best) in zip(rows, time_interleaved(sessions, args.repeats)):
            r["forward_ms"] = round(median, 1)
    cache = {"argv": sys.argv[1:], "machine": machine_line(), "threads": args.threads, "load_before": load_before,
             "load_after": load_avg(), "rows": rows}
    CACHE.write_text(json.dumps(cache, indent=1))
    update_section(SECTION, render(cache))
    print(render(cache))


if __name__ == "__main__":
    main()
