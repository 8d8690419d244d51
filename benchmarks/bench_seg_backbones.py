"""YOLACT backbones side by side (the paper's Table 1, for this project): one row per trained model.

    .venv/bin/python benchmarks/bench_seg_backbones.py \
        --model slim=src/p2ag/models/yolact_tomato.onnx --minutes slim=325 \
        --model effl0=runs/effl0_384/model.onnx --minutes effl0=72 [--int8 slim --int8 effl0] \
        [--size 384] [--threads 2] [--repeats 20] [--render]

Per model: initial weights (from the ONNX metadata), parameters, file MB, the network's forward
time in onnxruntime at 384 px and at the model's own size (round-robin, all models in the same run,
batch 1, median of ``--repeats``), ``segment()`` of a 1024x768 photo at the model's own threshold
(median over 10 val photos resized to 1024x768), and accuracy on the project's Laboro **val** split
(29 photos, the only tuning data): class-agnostic mask AP50 / AP and AP50 under each fixed
illuminant (``bench_seg_robustness.score_under_illuminants``, the same scoring as
``p2ag eval segmentation --split val``), and ripeness mask AP / AP50 with the shipped classifier.
Box AP50 on the eight photos of ``tomato-plant-factory-calib`` (micro tomatoes under purple LED light,
boxes only; no segmenter was trained or tuned on them) stands in for the plant-factory light.
``--int8 NAME`` adds NAME's int8 static quantization (``p2ag.segmentation.yolact.quantize``,
QDQ, calibrated on 32 training photos: 16 of the Laboro train split, 16 of extra-640) as a row.
``--yolo-python PY`` (a Python with ultralytics, e.g. /tmp/yolo-venv/bin/python) adds yolov8n-seg
(random weights, from its yaml, exported there) at the common size, float and its int8 QDQ copy
(onnxruntime static quantization calibrated on random inputs: speed does not depend on the
ranges), to the same round-robin as the YOLACT networks of that size.
Speeds at another size than a model's own are of the same network with random weights (speed
does not depend on them). Results are cached per file (SHA-256) in out/bench_seg_backbones.json;
the "Segmentation backbones (YOLACT)" section of docs/RESULTS.md is rendered from the cache.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_seg_robustness import SHARED, fmt, notes_and_decision, parse_models, score_under_illuminants, sha256  # noqa: E402
from bench_segmentation_models import YOLO_EXPORT, load_avg, median_segment_ms, open_session, time_interleaved  # noqa: E402
from results_md import machine_line, update_section  # noqa: E402

OUT = ROOT / "out"
CACHE = OUT / "bench_seg_backbones.json"
SECTION = "Segmentation backbones (YOLACT)"
LABORO = SHARED / "laboro-tomato"
PLANT_FACTORY = SHARED / "tomato-plant-factory-calib"


def plant_factory(path: Path, threads: int) -> dict | None:
    """Class-agnostic box AP of a model on the eight plant-factory photos (None when they are absent)."""
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    if not (PLANT_FACTORY / "annotations.json").exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        rep = evaluate_segmentation(PLANT_FACTORY / "images", PLANT_FACTORY / "annotations.json", Path(tmp) / "r.json",
                                    model=path, threads=threads, progress=False)
    a = rep["agnostic"]
    print(f"  {path.name} plant factory: box AP50 {a['box_ap50']:.3f}", flush=True)
    return {"images": rep["images"], "instances": rep["instances"], "box_ap50": a["box_ap50"], "box_ap": a["box_ap"]}


def describe(path: Path) -> dict:
    """Backbone, size, parameters, MB and initial weights of a YOLACT ONNX file."""
    import numpy as np
    import onnx
    from onnx import numpy_helper

    from p2ag.segmentation.yolact.config import METADATA_KEY

    mp = onnx.load(str(path))
    meta = json.loads({p.key: p.value for p in mp.metadata_props}[METADATA_KEY])
    params = sum(int(np.prod(numpy_helper.to_array(t).shape)) for t in mp.graph.initializer
                 if t.data_type in (onnx.TensorProto.FLOAT, onnx.TensorProto.FLOAT16, onnx.TensorProto.INT8))
    return {"backbone": meta["config"]["backbone"], "size": meta["input_size"], "params_m": round(params / 1e6, 2),
            "mb": round(path.stat().st_size / 1e6, 1), "initial_weights": meta.get("initial_weights") or "none (from scratch)",
            "quantization": meta.get("quantization"), "score_threshold": meta.get("score_threshold")}


def quantized(name: str, path: Path) -> Path:
    from p2ag.segmentation.yolact.quantize import calibration_images, quantize_int8

    out = OUT / f"{name}_int8.onnx"
    imgs = calibration_images(f"{LABORO}/train/annotations.json:{LABORO}/train/images:train", 16)
    imgs += calibration_images(f"{LABORO}/extra-640/annotations.json:{LABORO}/extra-640/images", 16)
    return quantize_int8(path, out, imgs)


def ripeness_scored(path: Path, threads: int) -> dict | None:
    """Ripeness mask AP on Laboro val with each mask scored once per class (``ripeness_scored`` of
    ``p2ag eval segmentation``), for a cache entry made before that block existed."""
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    d = LABORO / "train"
    with tempfile.TemporaryDirectory() as tmp:
        return evaluate_segmentation(d / "images", d / "annotations.json", Path(tmp) / "r.json", model=path, split="val",
                                     threads=threads, progress=False)["ripeness_scored"]


def segment_ms(path: Path, threads: int) -> float:
    import cv2

    from p2ag.io.splits import laboro_split
    from p2ag.segmentation.yolact.data import read_rgb
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    seg = YolactOnnxSegmenter(path, threads=threads)
    imgs = LABORO / "train" / "images"
    photos = [p for p in sorted(imgs.iterdir()) if laboro_split(p.name) == "val"][:10]
    return median_segment_ms(seg, [cv2.resize(read_rgb(p), (1024, 768), interpolation=cv2.INTER_AREA) for p in photos])


def yolo_networks(python: str, size: int, tmp: Path) -> list[tuple[str, Path, int]]:
    """yolov8n-seg at ``size`` exported by ``python`` (ultralytics), and its int8 QDQ copy: (name, file, actual size)."""
    import subprocess

    import numpy as np
    import onnx
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quant_pre_process, quantize_static

    subprocess.run([python, "-c", YOLO_EXPORT, str(tmp), str(size)], check=True, cwd=tmp, timeout=900,
                   capture_output=True, text=True)
    fp = tmp / f"yolov8n-seg_{size}.onnx"
    inp = onnx.load(str(fp)).graph.input[0]
    actual = inp.type.tensor_type.shape.dim[2].dim_value
    rng = np.random.default_rng(0)

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.left = 8

        def get_next(self):
            self.left -= 1
            return None if self.left < 0 else {inp.name: rng.uniform(0, 1, (1, 3, actual, actual)).astype(np.float32)}

    pre, q8 = tmp / "yolo_pre.onnx", tmp / f"yolov8n-seg_{size}_int8.onnx"
    quant_pre_process(str(fp), str(pre), skip_symbolic_shape=True)
    quantize_static(str(pre), str(q8), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    return [("yolov8n-seg", fp, actual), ("yolov8n-seg int8 (QDQ)", q8, actual)]


def speeds(models: dict[str, Path], size: int, threads: int, repeats: int, yolo_python: str | None = None) -> dict:
    """Forward ms of every model at its own size and at ``size`` (random weights where the sizes differ);
    with ``yolo_python``, yolov8n-seg (float and int8) at ``size`` in the same round-robin."""
    import torch

    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.export import export_onnx
    from p2ag.segmentation.yolact.model import Yolact

    res: dict = {"machine": machine_line(), "threads": threads, "repeats": repeats, "load_before": load_avg(), "rows": {}}
    with tempfile.TemporaryDirectory() as tmpd:
        groups: dict[int, list] = {}
        for name, path in models.items():
            d = describe(path)
            groups.setdefault(d["size"], []).append((name, "own", path))
            if d["size"] != size and not d["quantization"]:
                cfg = YolactConfig(backbone=d["backbone"], size=size)
                ck = Path(tmpd) / f"{name}_{size}.pt"
                torch.save({"config": cfg.to_dict(), "model": Yolact(cfg).state_dict(), "state": {}}, ck)
                groups.setdefault(size, []).append((name, "fixed", export_onnx(ck, Path(tmpd) / f"{name}_{size}.onnx")))
        if yolo_python:
            for name, path, actual in yolo_networks(yolo_python, size, Path(tmpd)):
                groups.setdefault(size, []).append((name, "yolo", path))
                res.setdefault("yolo", {})[name] = {"actual_size": actual}
        for s, group in groups.items():
            sessions = [open_session(p, (1, 3, s, s), threads) for _, _, p in group]
            for (name, kind, _), (ms, ms_min) in zip(group, time_interleaved(sessions, repeats)):
                if kind == "yolo":
                    res["yolo"][name].update(ms=round(ms, 1), ms_min=round(ms_min, 1))
                    continue
                row = res["rows"].setdefault(name, {})
                if kind == "own":
                    row.update(own_size=s, ms_own=round(ms, 1), ms_own_min=round(ms_min, 1))
                if s == size:
                    row.update(ms_fixed=round(ms, 1), ms_fixed_min=round(ms_min, 1))
            del sessions
        for name, path in models.items():
            res["rows"][name]["ms_segment_1024x768"] = segment_ms(path, threads)
            print(name, res["rows"][name], flush=True)
    res["size"] = size
    res["load_after"] = load_avg()
    return res


def slug(text: str) -> str:
    """A file-name-safe form of a section name: lower case, runs of other characters as one '_'."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def render(cache: dict) -> str:
    from p2ag.colour import ILLUMINANTS

    models = cache.get("models", {})
    if not models:
        return "Not measured yet."
    sp = cache.get("speed", {})
    size = sp.get("size", 384)
    ills = [k for k in ILLUMINANTS if k != "none"]
    lines = [f"`benchmarks/bench_seg_backbones.py`. {cache.get('machine', '')} Other jobs shared the 2 cores "
             f"(load average {sp.get('load_before', '?')}-{sp.get('load_after', '?')} during the timing). Accuracy on the "
             "project's Laboro **val** split (29 photos, 405 tomatoes; the only data anything was tuned on), scored as "
             "`p2ag eval segmentation --split val` (class-agnostic, detections down to score 0.05); per-light AP50 under "
             "the fixed illuminants of `p2ag.colour.ILLUMINANTS` as in `bench_seg_robustness.py`; ripeness mask AP with the "
             "shipped classifier, each mask in its most likely class at the segmenter's score (`ripeness`) and, where "
             "measured, once per class at the segmenter's score times the class probability (`ripeness_scored`, as COCO "
             f"scores detectors with class probabilities). Forward: onnxruntime, {sp.get('threads', '?')} threads, batch 1, median of "
             f"{sp.get('repeats', '?')} round-robin runs, all networks in the same run; `segment()` of a 1024x768 photo at "
             "the model's own score threshold (median of 10 val photos resized to 1024x768). Plant factory: class-agnostic "
             "box AP50 on the 8 photos of `tomato-plant-factory-calib` (purple LED light, 167 boxes; no segmenter was "
             "trained or tuned on them)."]
    head = (f"| backbone | initial weights | params M | MB | forward ms {size} px | forward ms own size | segment() ms "
            f"1024x768 | mask AP50 | mask AP | " + " | ".join(f"AP50 {k}" for k in ills)
            + " | ripeness mask AP / AP50 | ripeness scored by class, mask AP / AP50 | plant factory box AP50 | training min |\n|"
            + "---|" * (14 + len(ills)))
    for name, m in models.items():
        d, row = m["describe"], sp.get("rows", {}).get(name, {})
        rip = m.get("ripeness") or {}
        rs = m.get("ripeness_scored") or {}
        quant = " int8 (QDQ)" if d.get("quantization") else ""
        tag = " (shipped)" if cache.get("shipped") == name else ""
        head += (f"\n| {name}: {d['backbone']}{quant} {d['size']} px{tag} | {d['initial_weights']} | {d['params_m']} | {d['mb']} | "
                 f"{row.get('ms_fixed', '-')} | {row.get('ms_own', '-')} | {row.get('ms_segment_1024x768', '-')} | "
                 f"{fmt(m['per_illuminant']['none']['mask_ap50'])} | {fmt(m['per_illuminant']['none']['mask_ap'])} | "
                 + " | ".join(fmt(m["per_illuminant"][k]["mask_ap50"]) for k in ills)
                 + f" | {fmt(rip.get('mask_ap'))} / {fmt(rip.get('mask_ap50'))} | {fmt(rs.get('mask_ap'))} / {fmt(rs.get('mask_ap50'))}"
                 f" | {fmt((m.get('plant_factory') or {}).get('box_ap50'))}"
                 f" | {m.get('minutes', '-')} |")
    lines.append(head)
    yolo = sp.get("yolo") or {}
    if yolo:
        table = (f"yolov8n-seg in the same round-robin as the {size} px column (random weights, from ultralytics' yaml; "
                 "forward only, onnxruntime, the same threads), and each YOLACT row's forward at that size over it:\n\n"
                 "| network | input px | forward ms median (fastest) |\n|---|---|---|")
        for name, y in yolo.items():
            table += f"\n| {name} | {y.get('actual_size')} | {y.get('ms', '-')} ({y.get('ms_min', '-')}) |"
        ref = yolo.get("yolov8n-seg", {}).get("ms")
        ref8 = yolo.get("yolov8n-seg int8 (QDQ)", {}).get("ms")
        ratios = [f"{name}: {row['ms_fixed'] / ref:.2f}x yolov8n-seg float" + (f", {row['ms_fixed'] / ref8:.2f}x its int8 copy" if ref8 else "")
                  for name, row in sp.get("rows", {}).items() if ref and row.get("ms_fixed")]
        lines.append(table + ("\n\nRatios (median forward at " + f"{size} px): " + "; ".join(ratios) + "." if ratios else ""))
    lines += notes_and_decision(cache)
    return "\n\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=[], help="NAME=PATH of a YOLACT ONNX model (repeatable)")
    ap.add_argument("--minutes", action="append", default=[], help="NAME=MINUTES of training in all (repeatable)")
    ap.add_argument("--notes", action="append", default=[], help="NAME=TEXT printed under the table (repeatable)")
    ap.add_argument("--int8", action="append", default=[], help="NAME: also quantize that model to int8 and score it")
    ap.add_argument("--ship", default=None, help="NAME of the row shipped as src/p2ag/models/yolact_tomato.onnx")
    ap.add_argument("--decision", default=None, help="one paragraph on the choice")
    ap.add_argument("--size", type=int, default=384, help="the common input size of the speed column")
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime threads")
    ap.add_argument("--repeats", type=int, default=20, help="timed runs per network")
    ap.add_argument("--no-speed", action="store_true", help="score only")
    ap.add_argument("--yolo-python", default=None, help="a Python with ultralytics: time yolov8n-seg (float and int8) "
                    "at --size in the same round-robin")
    ap.add_argument("--no-score", action="store_true", help="time only (the speed of a network does not depend on its "
                    "weights: an interim export of a run times as its final one)")
    ap.add_argument("--render", action="store_true", help="only render docs/RESULTS.md from the cache")
    ap.add_argument("--section", default=SECTION, help="the docs/RESULTS.md section to write (another name than the "
                    "default keeps its own cache, out/bench_seg_backbones_<name>.json, and leaves the default section as it is)")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    cache_path = CACHE if args.section == SECTION else OUT / f"bench_seg_backbones_{slug(args.section)}.json"
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    models = parse_models(args.model)
    if not args.render:
        for name in args.int8:
            if name not in models:
                sys.exit(f"--int8 {name}: no --model of that name")
            models[f"{name}-int8"] = quantized(name, models[name])
        done = cache.setdefault("models", {})
        for name, path in models.items():
            digest = sha256(path)
            if name in done and done[name].get("sha256") != digest and args.no_score:
                done[name]["describe"] = describe(path)  # e.g. a re-export with more metadata, same weights
            if not args.no_score and done.get(name, {}).get("sha256") != digest:
                print(f"scoring {name} ({path})", flush=True)
                done[name] = {"path": str(path), "sha256": digest, "describe": describe(path),
                              **score_under_illuminants(path, args.threads)}
                cache_path.write_text(json.dumps(cache, indent=2))
            if not args.no_score and "ripeness_scored" not in done[name]:
                done[name]["ripeness_scored"] = ripeness_scored(path, args.threads)
                cache_path.write_text(json.dumps(cache, indent=2))
            if not args.no_score and "plant_factory" not in done[name]:
                done[name]["plant_factory"] = plant_factory(path, args.threads)
                cache_path.write_text(json.dumps(cache, indent=2))
        for opt, key in ((args.minutes, "minutes"), (args.notes, "notes")):
            for spec in opt:
                name, _, text = spec.partition("=")
                for n in (name, f"{name}-int8"):
                    if n in done:
                        done[n][key] = text
        cache["machine"] = machine_line()
        if args.ship:
            cache["shipped"] = args.ship
        if args.decision:
            cache["decision"] = args.decision
        if not args.no_speed and models:
            cache["speed"] = speeds(models, args.size, args.threads, args.repeats, args.yolo_python)
        cache_path.write_text(json.dumps(cache, indent=2))
    update_section(args.section, render(cache))
    print(f"updated {ROOT / 'docs' / 'RESULTS.md'}")


if __name__ == "__main__":
    main()
