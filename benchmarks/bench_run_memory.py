"""Peak memory of `p2ag run` against the number of frames (it streams: results are written and dropped).

    python benchmarks/bench_run_memory.py [--frames 5,300] [--size 640x480] [--segmenter classical]

Builds a synthetic 640x480 RGB-D frame folder (four distinct frames, the rest symbolic links to
them, so that building it is quick), runs `p2ag run` on the first N frames in a fresh interpreter
for each N, and writes the peak resident memory (ru_maxrss) into the section "Memory of p2ag run"
of docs/RELIABILITY.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_md import machine_line, update_section  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

CODE = ("import resource, sys\nfrom p2ag.cli import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")


def build(root: Path, n: int, size: tuple[int, int]) -> Path:
    import numpy as np

    from p2ag.io.frames import FrameFolderWriter
    from p2ag.synthetic import example_scene

    frames = [example_scene(seed=s, width=size[0], height=size[1])[0] for s in range(4)]
    src = root / "distinct"
    writer = FrameFolderWriter(src, frames[0].camera)
    for i, f in enumerate(frames):
        writer.add(f"d{i}", f.rgb, f.depth_m, f.T_base_cam)
    writer.close()
    folder = root / f"frames{n}"
    for sub in ("rgb", "depth"):
        (folder / sub).mkdir(parents=True)
        for k in range(n):
            (folder / sub / f"n{k:04d}.png").symlink_to(src / sub / f"d{k % 4}.png")
    (folder / "camera.json").symlink_to(src / "camera.json")
    del np
    return folder


def peak_mb(folder: Path, out: Path, segmenter: str) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", CODE, "run", "--frames", folder, "--out", out, "--segmenter", segmenter],
                         capture_output=True, text=True, env=env)
    if res.returncode:
        raise SystemExit(res.stderr)
    return int(res.stdout.strip().splitlines()[-1]) / 1024, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="5,300", help="comma-separated frame counts")
    ap.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of the frames")
    ap.add_argument("--segmenter", default="classical", help="segmenter of p2ag run")
    args = ap.parse_args()
    counts = [int(x) for x in args.frames.split(",")]
    size = tuple(int(x) for x in args.size.split("x"))
    rows = ["| frames | peak memory (MB) | wall clock (s) |", "|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            folder = build(Path(tmp) / f"b{n}", n, size)
            mb, s = peak_mb(folder, Path(tmp) / f"out{n}", args.segmenter)
            rows.append(f"| {n} | {mb:.0f} | {s:.1f} |")
            print(rows[-1], flush=True)
    body = "\n".join([
        f"`python benchmarks/bench_run_memory.py --frames {args.frames} --size {args.size} --segmenter {args.segmenter}`: "
        f"peak resident memory (ru_maxrss) of one `p2ag run` (with the shipped ripeness classifier and overlays) "
        f"on synthetic {args.size} RGB-D frames.",
        "",
        *rows,
        "",
        machine_line(),
    ])
    update_section("Memory of p2ag run", body, REPO / "docs" / "RELIABILITY.md")


if __name__ == "__main__":
    main()
