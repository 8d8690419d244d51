"""YOLACT segmentation: accuracy on the Laboro validation split and speed per backbone and size.

    .venv/bin/python benchmarks/bench_segmentation_models.py [--part accuracy|speed|all]
        [--backbones slim resnet18 resnet50] [--sizes 384 512 550] [--repeats 10] [--threads 2]
        [--yolo-python /tmp/yolo-venv/bin/python] [--ripeness-head MODEL.onnx --ripeness-head-notes TEXT]

accuracy: ``p2ag eval segmentation --split val`` for the shipped YOLACT model and the classical
baseline on the same photos (laboro-tomato/train, val split), results in out/bench_seg_*.json;
with ``--ripeness-head``, a YOLACT trained with the four ripeness classes is scored on its own
labels next to the shipped segmenter + classifier.
speed: each backbone's network (random weights: speed does not depend on them) exported to ONNX
and timed in onnxruntime, batch 1, median of ``--repeats`` runs after warm-up; the shipped
model's whole ``segment()`` (resize, network, Fast NMS, masks at 1024x768) on val photos; and,
when ``--yolo-python`` names a Python with ultralytics, a yolov8n-seg network (random weights,
from its yaml) exported there and timed here, in the same run, same threads.

Both parts cache their results in out/ and the "Segmentation (YOLACT)" section of
docs/RESULTS.md is rendered from whatever is cached.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
OUT = ROOT / "out"
SPEED_JSON = OUT / "bench_seg_speed.json"
ACC_JSON = OUT / "bench_seg_accuracy.json"

YOLO_EXPORT = r"""
import os, sys, shutil
os.environ["YOLO_OFFLINE"] = "1"  # no update checks
from pathlib import Path
from ultralytics import YOLO, settings
settings.update({"sync": False})  # no usage reporting
out = Path(sys.argv[1]); sizes = [int(s) for s in sys.argv[2:]]
for s in sizes:
    m = YOLO("yolov8n-seg.yaml")
    p = m.export(format="onnx", imgsz=s, simplify=False, dynamic=False, opset=17)
    shutil.move(p, out / f"yolov8n-seg_{s}.onnx")
"""


def open_session(path: Path, shape: tuple[int, ...], threads: int):
    """An onnxruntime session and its input, warmed up."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])
    static = sess.get_inputs()[0].shape
    if all(isinstance(d, int) for d in static):
        shape = tuple(static)  # yolov8 rounds the size up to its stride (550 -> 576)
    x = np.random.default_rng(0).uniform(0, 255, shape).astype(np.float32)
    if "yolo" in path.name:
        x /= 255.0
    feed = {sess.get_inputs()[0].name: x}
    for _ in range(3):
        sess.run(None, feed)
    return sess, feed


def time_interleaved(sessions: list, repeats: int) -> list[tuple[float, float]]:
    """Time every session once per round, ``repeats`` rounds, so load changes hit all of them alike."""
    samples: list[list[float]] = [[] for _ in sessions]
    for _ in range(repeats):
        for k, (sess, feed) in enumerate(sessions):
            t = time.perf_counter()
            sess.run(None, feed)
            samples[k].append(time.perf_counter() - t)
    return [(1000.0 * statistics.median(v), 1000.0 * min(v)) for v in samples]


def median_segment_ms(seg, rgbs: list) -> float:
    """Median milliseconds of ``seg.segment`` over ``rgbs`` (after one warm-up call)."""
    seg.segment(rgbs[0])
    t_all = []
    for rgb in rgbs:
        t = time.perf_counter()
        seg.segment(rgb)
        t_all.append(time.perf_counter() - t)
    return round(1000 * statistics.median(t_all), 1)


def load_avg() -> float:
    return round(os.getloadavg()[0], 2)


def speed(args) -> dict:
    import torch

    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.export import export_onnx
    from p2ag.segmentation.yolact.model import Yolact, count_parameters

    torch.set_num_threads(1)
    rows: list[dict] = []
    pending: list = []
    res = {"machine": machine_line(), "threads": args.threads, "repeats": args.repeats, "rows": rows,
           "load_before": load_avg()}
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for bb in args.backbones:
            for size in args.sizes:
                torch.manual_seed(0)
                cfg = YolactConfig(backbone=bb, size=size)
                model = Yolact(cfg)
                ck = tmp / f"{bb}_{size}.pt"
                torch.save({"config": cfg.to_dict(), "model": model.state_dict(), "state": {}}, ck)
                onnx_path = export_onnx(ck, tmp / f"{bb}_{size}.onnx", fp16_weights=False)
                pending.append((onnx_path, size, {"network": f"YOLACT {bb}", "size": size,
                                                  "params_m": round(count_parameters(model) / 1e6, 2)}))
        if args.yolo_python:
            try:
                subprocess.run([args.yolo_python, "-c", YOLO_EXPORT, str(tmp), *map(str, args.sizes)], check=True,
                               cwd=tmp, timeout=900, capture_output=True, text=True)
                import onnx

                for size in args.sizes:
                    p = tmp / f"yolov8n-seg_{size}.onnx"
                    actual = onnx.load(str(p)).graph.input[0].type.tensor_type.shape.dim[2].dim_value
                    pending.append((p, size, {"network": "yolov8n-seg", "size": size, "params_m": 3.4, "actual_size": actual}))
            except (subprocess.SubprocessError, OSError) as exc:
                res["yolo_error"] = f"{type(exc).__name__}: {str(getattr(exc, 'stderr', '') or exc)[-300:]}"
                print("yolov8n-seg not measured:", res["yolo_error"], flush=True)
        # time every network, round-robin (the same load for all), size by size to bound memory
        for size in args.sizes:
            group = [(p, row) for p, s_, row in pending if s_ == size]
            sessions = [open_session(p, (1, 3, size, size), args.threads) for p, _ in group]
            for (p, row), (ms, ms_min) in zip(group, time_interleaved(sessions, args.repeats)):
                row.update(ms=round(ms, 1), ms_min=round(ms_min, 1))
                rows.append(row)
                print(row, flush=True)
            del sessions
    shipped = ROOT / "src" / "p2ag" / "models" / "yolact_tomato.onnx"
    imgs = SHARED / "laboro-tomato" / "train" / "images"
    if shipped.exists() and imgs.is_dir():
        from p2ag.io.splits import laboro_split
        from p2ag.segmentation.yolact.data import read_rgb
        from p2ag.segmentation.yolact.runtime import YolactOnnxSegmenter

        seg = YolactOnnxSegmenter(shipped, threads=args.threads)
        photos = [p for p in sorted(imgs.iterdir()) if laboro_split(p.name) == "val"][:10]
        rgbs = [read_rgb(p) for p in photos]
        res["shipped"] = {"size": seg.size, "backbone": seg.cfg.backbone, "photos": len(rgbs),
                          "image_size": f"{rgbs[0].shape[1]}x{rgbs[0].shape[0]}",
                          "ms_segment": median_segment_ms(seg, rgbs),
                          "score_threshold": seg.score_threshold}
    res["load_after"] = load_avg()
    return res


def accuracy(args) -> dict:
    from p2ag.evaluation.segmentation_eval import evaluate_segmentation

    d = SHARED / "laboro-tomato" / "train"
    out = json.loads(ACC_JSON.read_text()) if ACC_JSON.exists() else {}
    out.update({"machine": machine_line(), "load_before": load_avg()})
    for name in args.segmenters:
        load = load_avg()
        out[name] = evaluate_segmentation(d / "images", d / "annotations.json", OUT / f"bench_seg_{name}_val.json",
                                          segmenter=name, split="val", threads=args.threads, progress=False)
        out[name]["load_avg"] = [load, load_avg()]
        print(name, out[name]["agnostic"], out[name]["ms_per_image"], flush=True)
    # simulated plants the model never saw (seeds of p2ag simulate's quarter-sphere views)
    sim = ROOT / "runs" / "sim_seg_val"
    if not (sim / "annotations.json").is_file():
        subprocess.run([sys.executable, "-m", "p2ag.cli", "simulate", "--out", str(sim), "--plants", "6", "--seed", "9100", "--overwrite"],
                       check=True, env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
    for name in args.segmenters:
        out[f"sim_{name}"] = evaluate_segmentation(sim, sim / "annotations.json", OUT / f"bench_seg_{name}_simval.json",
                                                   segmenter=name, threads=args.threads, progress=False)
        print("sim", name, out[f"sim_{name}"]["agnostic"], flush=True)
    if args.ripeness_head:  # a YOLACT trained with the four ripeness classes, scored on its own labels
        out["ripeness_head"] = evaluate_segmentation(d / "images", d / "annotations.json", OUT / "bench_seg_ripeness_head_val.json",
                                                     model=args.ripeness_head, split="val", threads=args.threads, progress=False)
        out["ripeness_head"]["notes"] = args.ripeness_head_notes
        print("ripeness head", out["ripeness_head"]["ripeness"], flush=True)
    out["load_after"] = load_avg()
    return out


def fmt(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def render() -> str:
    parts = []
    if ACC_JSON.exists():
        acc = json.loads(ACC_JSON.read_text())
        y = acc.get("yolact") or acc["classical"]
        parts.append(f"{acc['machine']} The 2 cores were shared with other jobs: timings are pessimistic.")
        parts.append(f"`benchmarks/bench_segmentation_models.py --part accuracy` = `p2ag eval segmentation --split val` on the "
                     f"project's validation split of laboro-tomato/train ({y['images']} photos, {y['instances']} annotated "
                     "tomatoes, full size), pycocotools, class-agnostic (every annotation is `tomato`). Detections down to "
                     "score 0.05 are scored. Laboro labels foreground fruit only, so unlabelled background fruit count as "
                     "false positives.")
        parts.append("| segmenter | mask AP | mask AP50 | mask AP75 | box AP | box AP50 | ms/image (2 threads) | load avg |\n|---|---|---|---|---|---|---|---|")
        for name in ("yolact", "classical"):
            if name not in acc:
                continue
            r = acc[name]
            a = r["agnostic"]
            label = f"YOLACT ({Path(r['model']).name})" if name == "yolact" else "classical baseline"
            parts[-1] += (f"\n| {label} | {fmt(a['mask_ap'])} | {fmt(a['mask_ap50'])} | {fmt(a['mask_ap75'])} | "
                          f"{fmt(a['box_ap'])} | {fmt(a['box_ap50'])} | {r['ms_per_image']} | {'-'.join(map(str, r.get('load_avg', []))) or '-'} |")
        parts.append("ms/image is the whole `segment()` on a full-size photo (YOLACT: resize, network, Fast NMS and up to 100 "
                     "masks at score >= 0.05). The model is far from the 0.85 mask AP50 aimed for: it was trained from scratch on "
                     "these two CPU cores, in stages on real photos and then real photos plus simulated plants "
                     "(src/p2ag/models/yolact_tomato.md gives the stages and their minutes); the classical colour baseline is much weaker "
                     "still on these cluttered greenhouse photos.")
        sims = [(n, acc[f"sim_{n}"]) for n in ("yolact", "classical") if f"sim_{n}" in acc]
        if sims:
            rows = "\n".join(f"| {'YOLACT' if n == 'yolact' else 'classical baseline'} | {fmt(r['agnostic']['mask_ap'])} | "
                             f"{fmt(r['agnostic']['mask_ap50'])} | {fmt(r['agnostic']['box_ap50'])} | {r['ms_per_image']} |" for n, r in sims)
            parts.append(f"Simulated plants never trained on (`p2ag simulate --plants 6 --seed 9100`, {sims[0][1]['images']} "
                         f"quarter-sphere views at 640x480, {sims[0][1]['instances']} fruit masks):\n\n"
                         "| segmenter | mask AP | mask AP50 | box AP50 | ms/image |\n|---|---|---|---|---|\n" + rows)
        rip = y.get("ripeness")
        if rip:
            parts.append(f"Ripeness (YOLACT + classifier `{y.get('classifier')}`, Laboro classes mapped to ripe/half_ripe/unripe): "
                         f"mask AP {fmt(rip['mask_ap'])}, mask AP50 {fmt(rip['mask_ap50'])}, box AP50 {fmt(rip['box_ap50'])}.")
        head = acc.get("ripeness_head")
        if head and head.get("ripeness"):
            rows = [("shipped one-class YOLACT + classifier `" + str(y.get("classifier")) + "`", y), ("YOLACT with a ripeness head (" +
                    Path(head["model"]).name + ")", head)]
            table = ("| perception | ripeness mask AP | ripeness mask AP50 | ripeness box AP50 | agnostic mask AP50 |\n|---|---|---|---|---|")
            for label, r in rows:
                table += (f"\n| {label} | {fmt(r['ripeness']['mask_ap'])} | {fmt(r['ripeness']['mask_ap50'])} | "
                          f"{fmt(r['ripeness']['box_ap50'])} | {fmt(r['agnostic']['mask_ap50'])} |")
            parts.append("Ripeness head against the separate classifier (`--part accuracy --ripeness-head MODEL`, Laboro val, "
                         "the same mapping of Laboro's classes):\n\n" + table + (f"\n\n{head['notes']}" if head.get("notes") else ""))
    if SPEED_JSON.exists():
        sp = json.loads(SPEED_JSON.read_text())
        parts.append(f"Speed: {sp['machine']} (1-minute load average {sp['load_before']}-{sp['load_after']})")
        parts.append(f"`benchmarks/bench_segmentation_models.py --part speed`: network forward pass only, batch 1, onnxruntime "
                     f"{sp['threads']} threads, median (fastest) of {sp['repeats']} runs after 3 warm-ups, float32; the networks of "
                     "one size are timed round-robin, so a change of load hits them alike. On a shared "
                     "machine the fastest run is the better estimate of an idle one.")
        sizes = sorted({r["size"] for r in sp["rows"]})
        nets = list(dict.fromkeys(r["network"] for r in sp["rows"]))
        table = "| network | params (M) | " + " | ".join(f"{s} px (ms)" for s in sizes) + " |\n|---|---|" + "---|" * len(sizes)
        for n in nets:
            cells = {r["size"]: r for r in sp["rows"] if r["network"] == n}
            p = next(iter(cells.values()))["params_m"]
            table += f"\n| {n} | {p} | " + " | ".join(f"{cells[s]['ms']} ({cells[s].get('ms_min', '-')})" if s in cells else "-" for s in sizes) + " |"
        parts.append(table)
        if max(sp["load_before"], sp["load_after"]) > 1.0:
            parts.append(f"Other jobs shared the cores during this run (load average {sp['load_before']} before, "
                         f"{sp['load_after']} after), so absolute times are pessimistic; rows of one size were timed "
                         "round-robin and compare fairly.")
        odd = [r for r in sp["rows"] if r.get("actual_size") and r["actual_size"] != r["size"]]
        if odd:
            parts.append("yolov8n-seg rounds its input up to a multiple of 32: " + ", ".join(
                f"the {r['size']} px column ran at {r['actual_size']} px" for r in odd) + ".")
        if not any(r["network"] == "yolov8n-seg" for r in sp["rows"]):
            parts.append("yolov8n-seg was not measured in this run" + (f" ({sp['yolo_error']})" if sp.get("yolo_error") else
                         " (no `--yolo-python` with ultralytics given)") + ": no figure for it is reported here; section "
                         "\"Segmentation under other lights\" times it against the shipped model in one run.")
        if sp.get("shipped"):
            s = sp["shipped"]
            parts.append(f"Shipped model end to end (`YolactOnnxSegmenter.segment`: resize, network, Fast NMS, masks at "
                         f"{s['image_size']}, score threshold {s['score_threshold']}): median {s['ms_segment']} ms per photo "
                         f"over {s['photos']} val photos ({s['backbone']}, {s['size']} px).")
    return "\n\n".join(parts) if parts else "Not measured yet."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", choices=("accuracy", "speed", "all", "render"), default="all", help="what to measure")
    ap.add_argument("--segmenters", nargs="+", default=["yolact", "classical"], help="segmenters to evaluate (accuracy)")
    ap.add_argument("--backbones", nargs="+", default=["slim", "resnet18", "resnet50"], help="backbones to time")
    ap.add_argument("--sizes", nargs="+", type=int, default=[384, 512, 550], help="input sizes to time")
    ap.add_argument("--repeats", type=int, default=10, help="timed runs per network (median)")
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime threads")
    ap.add_argument("--yolo-python", default=None, help="a Python with ultralytics, to export yolov8n-seg for comparison")
    ap.add_argument("--ripeness-head", default=None, help="ONNX model of a YOLACT trained with --classes ripeness, scored "
                    "against the shipped segmenter + classifier (accuracy)")
    ap.add_argument("--ripeness-head-notes", default="", help="one line on how that model was trained, printed under its table")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if args.part in ("accuracy", "all"):
        if not (SHARED / "laboro-tomato" / "train").is_dir():
            sys.exit(f"accuracy needs {SHARED}/laboro-tomato/train")
        ACC_JSON.write_text(json.dumps(accuracy(args), indent=2))
    if args.part in ("speed", "all"):
        SPEED_JSON.write_text(json.dumps(speed(args), indent=2))
    update_section("Segmentation (YOLACT)", render())
    print(f"updated {ROOT / 'docs' / 'RESULTS.md'}")


if __name__ == "__main__":
    main()
