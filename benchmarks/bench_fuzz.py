"""Run the fuzz suite (tests/fuzz) and write its figures into docs/RELIABILITY.md.

    python benchmarks/bench_fuzz.py            # the quick part (what `make test` runs)
    python benchmarks/bench_fuzz.py --slow     # also the slow part (default segmenter, bombs, signals)

The section "Fuzz figures" lists the cases per fault class and how they ended (rejected with one
line and exit 2, or fine with exit 0 and strict JSON), the tests that passed, and the time taken.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RELIABILITY = REPO / "docs" / "RELIABILITY.md"

CLASS_TEXT = {
    "camera_numbers": "absurd numbers in camera.json (10^400, 1e-300, 1e308, NaN, Infinity, strings, null, ...)",
    "decompression_bomb": "small PNG/JPEG files declaring 20000x20000 to 2e9x1 pixels",
    "depth": "depth images of the wrong kind, size or range",
    "image_bitflip": "bit flips in PNG, JPEG and depth files",
    "image_bitflip_allowed": "bit flips in JPEG data with --allow-corrupt-jpeg",
    "image_truncated": "truncated PNG, JPEG and depth files",
    "json_structure": "camera.json nested 100000 deep, not JSON, not UTF-8, truncated, wrong types",
    "model_file": "ripeness .npz files: extra or oversized arrays, NaN/inf, wrong shapes, not a zip, a FIFO",
    "not_a_file": "dangling/looping symlinks, FIFOs, folders, /dev/zero, sockets named as inputs",
    "not_an_image": "empty, text, random, GIF, BMP, wrong size; RGBA, grey and 16-bit PNGs (fine)",
    "options": "option values out of range for run, demo, simulate, train, eval, bench",
    "output_folder": "--out '', inside the input, a file, names taken by folders, 245-char names, markup in paths, a held lock",
    "pose": "T_base_cam with 10^400, NaN, 1e300, scale, reflection, wrong shapes",
    "tiny_frame": "frames of 1x1 to 40x1 pixels (fine: no NaN in the output)",
    "coco_file": "COCO files for eval segmentation: NaN/1e30/string polygons, ids 'x'/1.5/null, missing keys, bad RLE",
    "onnx_metadata": "YOLACT models whose metadata says score_threshold 'abc'/NaN, nms_iou 7, size 10^400, not JSON",
    "pick_model": "pick models with NaN/10^400/string intercept, threshold 2, zero scale, short or null coef",
}


def run_suite(slow: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "fuzz.json"
        env = dict(os.environ, P2AG_FUZZ_REPORT=str(report), PYTHONPATH=str(REPO / "src"))
        env.setdefault("MUJOCO_GL", "egl")
        marker = [] if slow else ["-m", "not slow"]
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *marker, "tests/fuzz"],
                             cwd=REPO, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        summary = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else res.stderr[-300:]
        failed = [line.split(" ", 1)[1].split(" - ")[0] for line in res.stdout.splitlines() if line.startswith("FAILED ")]
        if failed:
            print(res.stdout[-6000:], file=sys.stderr)
        data = json.loads(report.read_text()) if report.exists() else {"cases": 0, "classes": {}}
    data.update(seconds=seconds, summary=re.sub(r"\x1b\[[0-9;]*m", "", summary), returncode=res.returncode, failed=failed)
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slow", action="store_true", help="also run the slow-marked tests")
    args = ap.parse_args()
    data = run_suite(args.slow)
    rows = ["| fault class | what the cases hold | cases | rejected (exit 2, one line) | fine (exit 0, strict JSON) |",
            "|---|---|---:|---:|---:|"]
    total = {"rejected": 0, "fine": 0}
    for cls, outcomes in data["classes"].items():
        n = sum(outcomes.values())
        other = {k: v for k, v in outcomes.items() if k not in ("rejected", "fine")}
        for k in total:
            total[k] += outcomes.get(k, 0)
        extra = f" ({', '.join(f'{v} {k}' for k, v in other.items())})" if other else ""
        rows.append(f"| {cls} | {CLASS_TEXT.get(cls, '')} | {n} | {outcomes.get('rejected', 0)} | {outcomes.get('fine', 0)}{extra} |")
    rows.append(f"| **all** | {len(data['classes'])} classes | **{data['cases']}** | {total['rejected']} | {total['fine']} |")
    part = "quick and slow parts" if args.slow else "the quick part (`-m \"not slow\"`, what `make test` runs)"
    body = "\n".join([
        f"`python benchmarks/bench_fuzz.py{' --slow' if args.slow else ''}`: {part} of `tests/fuzz`, "
        f"pytest said: `{data['summary']}` ({data['seconds']:.0f} s wall clock, exit {data['returncode']})"
        + (f"; failed: {', '.join(f'`{t}`' for t in data['failed'])}." if data["failed"] else "."),
        "",
        *rows,
        "",
        "Every rejected case was checked for exit status 2, exactly one stderr line starting `p2ag: error:`, no "
        "traceback and nothing new in the output folder; every fine case for exit 0, no codec chatter on stderr, "
        "strict-JSON records (no NaN/Infinity) for every frame and `run.json` complete. A case that is neither "
        "fails the suite, so a passing run means no case ended any other way.",
        "",
        machine_line(),
    ])
    update_section("Fuzz figures", body, RELIABILITY)
    print(body)


if __name__ == "__main__":
    main()
