"""YOLACT under other lights: Laboro val mask AP50 per fixed illuminant, and forward time against yolov8n-seg.

    .venv/bin/python benchmarks/bench_seg_robustness.py --model shipped=src/p2ag/models/yolact_tomato.onnx \
        [--model NAME=PATH ...] [--ship NAME] [--threads 1] [--yolo-python PY] [--repeats 20] [--notes TEXT]

accuracy: every model segments the project's validation split of laboro-tomato/train (29 photos)
untouched and under each fixed illuminant of :data:`p2ag.colour.ILLUMINANTS` (``apply_illuminant``
on the decoded photo), scored as ``p2ag eval segmentation --split val`` does (pycocotools,
class-agnostic, detections down to score 0.05). The untouched row is also run through
``evaluate_segmentation`` itself, and must agree. Results are cached per model file (SHA-256)
in out/bench_seg_robustness.json, so a rerun only scores new files.
speed: the network of each model and, with ``--yolo-python`` (a Python with ultralytics), a
yolov8n-seg network at the same size (random weights), timed round-robin in the same run
(``bench_segmentation_models.open_session`` / ``time_interleaved``).
The 2026-12-15 run used ``--yolo-python`` = a small wrapper running the shared venv's Python with
``PYTHONPATH`` on ultralytics 8.4.190, ultralytics-thop 2.2.3, torchvision 0.28.0 and polars 2.1.0
installed by ``pip install --target DIR --no-deps`` (the yolov8n-seg network is built from its yaml,
nothing is downloaded).

The "Segmentation under other lights (YOLACT)" section of docs/RESULTS.md is rendered from the
cache; ``--ship NAME`` marks the model shipped as src/p2ag/models/yolact_tomato.onnx.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_segmentation_models import YOLO_EXPORT, load_avg, open_session, time_interleaved  # noqa: E402
from results_md import machine_line, update_section  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
OUT = ROOT / "out"
CACHE = OUT / "bench_seg_robustness.json"
SECTION = "Segmentation under other lights (YOLACT)"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def score_under_illuminants(model: Path, threads: int) -> dict:
    """{illuminant: agnostic COCO metrics} on Laboro val, plus the untouched run of evaluate_segmentation."""
    from p2ag.colour import ILLUMINANTS, apply_illuminant
    from p2ag.evaluation.coco_metrics import coco_ap
    from p2ag.evaluation.segmentation_eval import AP_SCORE_THRESHOLD, evaluate_segmentation
    from p2ag.io.splits import laboro_split
    from p2ag.segmentation.yolact.data import read_coco, read_rgb
    from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

    d = SHARED / "laboro-tomato" / "train"
    gt = read_coco(d / "annotations.json")
    chosen = [im for im in gt["images"] if laboro_split(im["file_name"]) == "val"]
    ids = [im["id"] for im in chosen]
    photos = {im["id"]: read_rgb(d / "images" / im["file_name"]) for im in chosen}
    seg = YolactOnnxSegmenter(model, threads=threads, score_threshold=AP_SCORE_THRESHOLD)
    per = {}
    for name, ill in ILLUMINANTS.items():
        preds = {i: seg.segment(apply_illuminant(rgb, ill)) for i, rgb in photos.items()}
        per[name] = coco_ap(gt, preds, ids)
        print(f"  {model.name} {name}: mask AP50 {per[name]['mask_ap50']:.3f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        ref = evaluate_segmentation(d / "images", d / "annotations.json", Path(tmp) / "r.json", model=model, split="val",
                                    threads=threads, progress=False)
    if abs(ref["agnostic"]["mask_ap50"] - per["none"]["mask_ap50"]) > 1e-9:
        raise SystemExit(f"untouched loop and p2ag eval segmentation disagree: {per['none']} vs {ref['agnostic']}")
    casts = [k for k in per if k != "none"]
    return {"images": len(ids), "instances": ref["instances"], "per_illuminant": per, "eval_segmentation": ref["agnostic"],
            "ripeness": ref["ripeness"], "ripeness_scored": ref.get("ripeness_scored"), "classifier": ref["classifier"],
            "ms_per_image": ref["ms_per_image"],
            "ms_per_image_runtime": ref["ms_per_image_runtime"],
            "cast_mean_ap50": sum(per[k]["mask_ap50"] for k in casts) / len(casts),
            "cast_mean_ap": sum(per[k]["mask_ap"] for k in casts) / len(casts),
            "worst_cast": min(casts, key=lambda k: per[k]["mask_ap50"])}


def speed(models: dict[str, Path], size: int, threads: int, repeats: int, yolo_python: str | None) -> dict:
    res: dict = {"machine": machine_line(), "threads": threads, "repeats": repeats, "size": size, "load_before": load_avg()}
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        group = [(name, p) for name, p in models.items()]
        if yolo_python:
            try:
                subprocess.run([yolo_python, "-c", YOLO_EXPORT, str(tmp), str(size)], check=True, cwd=tmp, timeout=900,
                               capture_output=True, text=True)
                group.append(("yolov8n-seg", tmp / f"yolov8n-seg_{size}.onnx"))
            except (subprocess.SubprocessError, OSError) as exc:
                res["yolo_error"] = f"{type(exc).__name__}: {str(getattr(exc, 'stderr', '') or exc)[-300:]}"
                print("yolov8n-seg not measured:", res["yolo_error"], flush=True)
        sessions = [open_session(p, (1, 3, size, size), threads) for _, p in group]
        times = time_interleaved(sessions, repeats)
    res["rows"] = [{"network": n, "ms": round(ms, 1), "ms_min": round(mn, 1)} for (n, _), (ms, mn) in zip(group, times)]
    res["load_after"] = load_avg()
    for r in res["rows"]:
        print(r, flush=True)
    return res


def fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def parse_models(specs: list[str]) -> dict[str, Path]:
    """``--model NAME=PATH`` options as {name: path}; exits naming a spec whose file is missing."""
    models = {}
    for spec in specs:
        name, _, path = spec.partition("=")
        if not path or not Path(path).is_file():
            sys.exit(f"--model {spec}: want NAME=PATH of an existing file")
        models[name] = Path(path)
    return models


def notes_and_decision(cache: dict) -> list[str]:
    """The paragraphs under a model table: each model's notes, then the decision."""
    notes = [f"- {name}: {m['notes']}" for name, m in cache.get("models", {}).items() if m.get("notes")]
    return (["\n".join(notes)] if notes else []) + ([cache["decision"]] if cache.get("decision") else [])


def render(cache: dict) -> str:
    from p2ag.colour import ILLUMINANTS

    models = cache.get("models", {})
    if not models:
        return "Not measured yet."
    ills = list(ILLUMINANTS)
    parts = [f"{cache.get('machine', '')} Other jobs shared the 2 cores."]
    any_m = next(iter(models.values()))
    parts.append(f"`benchmarks/bench_seg_robustness.py`: the project's Laboro validation split ({any_m['images']} photos, "
                 f"{any_m['instances']} tomatoes) untouched and under the fixed illuminants of `p2ag.colour.ILLUMINANTS` "
                 "(von Kries gains in linear RGB, then gamma: " + ", ".join(
                     f"{k} {tuple(ILLUMINANTS[k].gains)}" + (f" gamma {ILLUMINANTS[k].gamma}" if ILLUMINANTS[k].gamma != 1 else "")
                     for k in ills if k != "none") + "), applied to each decoded photo; class-agnostic mask AP50 as "
                 "`p2ag eval segmentation --split val` scores it (the untouched column is that command's own result).")
    head = "| model | " + " | ".join(ills) + " | cast mean | worst cast | mask AP untouched / cast mean |\n|---|" + "---|" * (len(ills) + 3)
    for name, m in models.items():
        per = m["per_illuminant"]
        head += (f"\n| {name}{' (shipped)' if cache.get('shipped') == name else ''} | " + " | ".join(fmt(per[k]["mask_ap50"]) for k in ills)
                 + f" | {fmt(m['cast_mean_ap50'])} | {m['worst_cast']} {fmt(per[m['worst_cast']]['mask_ap50'])} | "
                   f"{fmt(per['none']['mask_ap'])} / {fmt(m['cast_mean_ap'])} |")
    parts.append(head)
    parts += notes_and_decision(cache)
    sp = cache.get("speed")
    if sp:
        rows = "\n".join(f"| {r['network']} | {r['ms']} | {r['ms_min']} |" for r in sp["rows"])
        parts.append(f"Forward pass at {sp['size']} px, same run, round-robin ({sp['machine']} onnxruntime {sp['threads']} "
                     f"thread(s), batch 1, median and fastest of {sp['repeats']} runs, load average {sp['load_before']}-"
                     f"{sp['load_after']}):\n\n| network | median ms | fastest ms |\n|---|---|---|\n" + rows)
        if not any(r["network"] == "yolov8n-seg" for r in sp["rows"]):
            parts.append("yolov8n-seg was not measured in this run" + (f" ({sp['yolo_error']})." if sp.get("yolo_error") else "."))
    return "\n\n".join(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=[], help="NAME=PATH of a YOLACT ONNX model (repeatable)")
    ap.add_argument("--notes", action="append", default=[], help="NAME=TEXT: how that model was trained (repeatable)")
    ap.add_argument("--ship", default=None, help="NAME of the model shipped as src/p2ag/models/yolact_tomato.onnx")
    ap.add_argument("--decision", default=None, help="one paragraph on which model is shipped and why")
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime threads")
    ap.add_argument("--speed", action="store_true", help="also time the forward pass (with --yolo-python: against yolov8n-seg)")
    ap.add_argument("--yolo-python", default=None, help="a Python with ultralytics, to export yolov8n-seg")
    ap.add_argument("--repeats", type=int, default=20, help="timed runs per network")
    ap.add_argument("--render", action="store_true", help="only render docs/RESULTS.md from the cache")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    cache = json.loads(CACHE.read_text()) if CACHE.exists() else {}
    models = parse_models(args.model)
    if not args.render:
        if not (SHARED / "laboro-tomato" / "train").is_dir():
            sys.exit(f"needs {SHARED}/laboro-tomato/train")
        done = cache.setdefault("models", {})
        for name, path in models.items():
            digest = sha256(path)
            if done.get(name, {}).get("sha256") != digest:
                print(f"scoring {name} ({path})", flush=True)
                done[name] = {"path": str(path), "sha256": digest, **score_under_illuminants(path, args.threads)}
            CACHE.write_text(json.dumps(cache, indent=2))
        for spec in args.notes:
            name, _, text = spec.partition("=")
            if name in done:
                done[name]["notes"] = text
        cache["machine"] = machine_line()
        if args.ship:
            cache["shipped"] = args.ship
        if args.decision:
            cache["decision"] = args.decision
        if args.speed and models:
            from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

            size = YolactOnnxSegmenter(next(iter(models.values()))).size
            cache["speed"] = speed(models, size, args.threads, args.repeats, args.yolo_python)
        CACHE.write_text(json.dumps(cache, indent=2))
    update_section(SECTION, render(cache))
    print(f"updated {ROOT / 'docs' / 'RESULTS.md'}")


if __name__ == "__main__":
    main()
