"""Cycle time before and after a speed-only change: `p2ag bench` per stage for two checkouts, in turn
in the same run, then the section "Cycle time: faster classification and fusion" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_cycle_speed.py [--old REF] [--plants 3] [--repeats 5] [--seed 200]
        [--rounds 1] [--from-json]

`--old REF` (a git ref, default the commit this speed work started from) is exported with `git
archive` to out/bench/speed_old/ and imported from there (PYTHONPATH); the new version is this
worktree's src/. Each version runs `p2ag bench --plants N --repeats R --seed S` (ideal depth) twice:
as shipped (wall clock, 2 segmenter threads), and with one segmenter thread and every stage timer
reading the process's CPU time (`time.process_time`, as benchmarks/bench_harvest_order.py does),
which the other jobs on a shared machine inflate less. The versions alternate (old, new, old, new),
so a drift of the machine's load falls on both. Seeds 200.. are the harvest TUNING plants.
Reports: out/bench/speed_{old,new}_{wall,cpu}_{round}.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import io
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
OUT = ROOT / "out" / "bench"
SECTION = "Cycle time: faster classification and fusion"
DEFAULT_OLD = "c09b431"  # main when this speed work began (2026-12-21)
STAGES = ("segmentation", "classification", "measurement", "fusion", "decision", "confirming_look")

from results_md import machine_line, update_section  # noqa: E402

CHILD = r"""
import json, os, sys, time
os.environ.setdefault("MUJOCO_GL", "egl")
out, plants, repeats, seed, mode = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
import p2ag
from p2ag.commands.bench import run_bench
load0 = os.getloadavg()[0]
t0, c0 = time.perf_counter(), time.process_time()
if mode == "cpu":
    time.perf_counter = time.process_time  # every stage timer of the run reads CPU seconds
    rep = run_bench(out, plants, repeats, seed, "ideal", threads=1)
else:
    rep = run_bench(out, plants, repeats, seed, "ideal")
rep["src"] = os.path.dirname(p2ag.__file__)
rep["load_average"] = [round(load0, 1), round(os.getloadavg()[0], 1)]
rep["process_cpu_s"] = round(time.process_time() - c0, 1)
open(out, "w").write(json.dumps(rep, indent=1))
"""


def export_old(ref: str) -> Path:
    dest = OUT / "speed_old"
    stamp = dest / ".ref"
    if stamp.exists() and stamp.read_text() == ref:
        return dest
    if dest.exists():
        subprocess.run(["rm", "-rf", str(dest)], check=True)
    dest.mkdir(parents=True)
    data = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "src"], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    stamp.write_text(ref)
    return dest


def run_one(label: str, src: Path, mode: str, k: int, args) -> dict:
    path = OUT / f"speed_{label}_{mode}_{k}.json"
    env = dict(os.environ, PYTHONPATH=str(src / "src"))
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", CHILD, str(path), str(args.plants), str(args.repeats), str(args.seed), mode],
                   check=True, env=env, cwd=ROOT)
    rep = json.loads(path.read_text())
    assert Path(rep["src"]).resolve().is_relative_to(src.resolve()), rep["src"]  # it ran the version it names
    print(f"{label} {mode} round {k}: cycle + look {rep['cycle_with_confirming_look_ms_median']:.0f} ms "
          f"({time.perf_counter() - t:.0f} s, load {rep['load_average']})", flush=True)
    return rep


def row(label: str, mode: str, reps: list[dict]) -> str:
    def med(f):
        return statistics.median(f(r) for r in reps)
    s = [med(lambda r, k=k: r["stage_ms_median"][k]) for k in STAGES]
    own = s[1] + s[2] + s[3] + s[5]
    return (f"| {label} | {mode} | " + " | ".join(f"{v:.1f}" for v in s) + f" | {own:.0f} | "
            f"{med(lambda r: r['cycle_ms_median']):.0f} | {med(lambda r: r['cycle_with_confirming_look_ms_median']):.0f} / "
            f"{med(lambda r: r['cycle_with_confirming_look_ms_p90']):.0f} | "
            f"{', '.join(str(r['load_average']) for r in reps)} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", default=DEFAULT_OLD)
    ap.add_argument("--plants", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--modes", nargs="+", default=["cpu", "wall"], choices=["cpu", "wall"])
    ap.add_argument("--from-json", action="store_true", help="only rebuild the section from out/bench/speed_*.json")
    ap.add_argument("--section", default=SECTION, help="the docs/RESULTS.md section to write")
    ap.add_argument("--load-note", default="The 2 cores were shared with other jobs (a segmenter training and other helpers' runs); ",
                    help="what else ran on the machine, before the load averages' sentence")
    ap.add_argument("--note", action="append", default=[], help="with another --section: a note (repeatable)")
    ap.add_argument("--change", default="the stages this change works on",
                    help="what *own* stands for, in words")
    args = ap.parse_args()
    if args.seed < 4020 and args.seed + args.plants > 4000:
        print("plants 4000..4019 are held out; time tuning plants", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    new_ref = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "src"], capture_output=True, text=True).stdout.strip())
    reps: dict[tuple[str, str], list[dict]] = {}
    if not args.from_json:
        old_src = export_old(args.old)
        for stale in OUT.glob("speed_*_*_*.json"):  # an earlier run's rounds would mix with this one's in --from-json
            stale.unlink()
        for mode in args.modes:
            for k in range(args.rounds):
                for label, src in (("old", old_src), ("new", ROOT)):
                    reps.setdefault((label, mode), []).append(run_one(label, src, mode, k, args))
        (OUT / "speed_meta.json").write_text(json.dumps({"old": args.old, "new": new_ref + (" + uncommitted" if dirty else ""),
                                                         "rounds": args.rounds, "modes": args.modes}))
    else:
        for p in sorted(OUT.glob("speed_*_*_*.json")):
            _, label, mode, _ = p.stem.split("_")
            reps.setdefault((label, mode), []).append(json.loads(p.read_text()))
    meta = json.loads((OUT / "speed_meta.json").read_text())
    first = next(iter(reps.values()))[0]
    lines = [machine_line() + " " + args.load_note +
             "the load averages (1 min, at the start and the end of each run) are in the table.", "",
             f"`benchmarks/bench_cycle_speed.py`: `p2ag bench --plants {first['plants']} --repeats {first['repeats']} "
             f"--seed {args.seed}` (harvest TUNING plants 200.., saved {first['image_size'][0]}x{first['image_size'][1]} "
             f"ideal-depth views, {first['segmenter']}, classifier {first['classifier']}) for the code before "
             f"(`{meta['old']}`, exported with `git archive`) and after (`{meta['new']}`), run in turn in the same call "
             f"({meta['rounds']} round(s); the median over rounds). *cpu*: one segmenter thread, every stage timer reading "
             "the process's CPU time (`time.process_time`); *wall*: as `p2ag bench` reports (2 threads, wall clock). "
             "Median milliseconds per four-view cycle. *own* = classification + measurement + fusion + the confirming "
             "look: " + args.change + " (the confirming look includes its close-up's segmentation).", "",
             "| version | timer | segmentation | classification | measurement | fusion | decision | confirming look | own | "
             "four-view cycle | cycle + confirming look (median / p90) | load average |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for mode in ("cpu", "wall"):
        for label in ("old", "new"):
            if (label, mode) in reps:
                lines.append(row({"old": "before", "new": "after"}[label], mode, reps[(label, mode)]))
    specific = ["- What changed (speed only; the outputs stay the same: while working, the features, observations, map "
              "fruits, decisions and the confirming look's verdict on the saved views of these three plants were "
              "compared old against new and were equal to the last bit, the timings apart; the tests named below pin "
              "each step against a plain reference): `p2ag.pipeline` runs numpy's BLAS on one thread from its first "
              "frame (`one_blas_thread`): the segmenter's threaded mask-assembly product had left an OpenBLAS worker "
              "busy-waiting after every segmentation, and on 2 cores it ate the CPU of the stages after it (the next "
              "view's segmentation included), which the *cpu* rows counted as theirs; the crop features take their quantiles from one sort with numpy's "
              "own formula, the mask's box from `cv2.boundingRect`, the LBP codes from one `np.packbits`, the dark / "
              "pale shares from the uint8 HSV; `mask_bbox` reads a bool mask in place. Tests: "
              "tests/classification/test_features_fast.py, tests/test_pipeline_blas.py.",
              "- Most of the gain is the BLAS thread (it is the only change that touches segmentation, measurement "
              "and fusion, and they fell too): the feature code itself got only a little faster. Tried and dropped as no faster "
              "on this machine: every crop's colour and texture statistics of an image computed together in one set "
              "of numpy calls, and a sphere fit with its arrays allocated once."]
    general = ["- *confirming look* reads 0 as a median: at the first decision of these three plants only one "
               "(201) has a target to confirm, so two cycles of three have no close-up; the p90 of the cycle + look "
               "column includes it.",
               "- Target of issue 19: the four-view cycle plus the confirming look <= 350 ms median. The *cpu* rows "
               "are the cost of a cycle on one free core; the *wall* rows are inflated several times by the other "
               "jobs on the 2 shared cores and say little about a robot's own computer."]
    if args.section != SECTION:  # another change: its own notes (the run of 2026-12-21's are about that run)
        specific = [f"- {n}" for n in args.note]
        general = ["- Target of issue 19: the four-view cycle plus the confirming look <= 350 ms median. The *cpu* rows "
                   "are the cost of a cycle on one free core; the *wall* rows are what `p2ag bench` reports (2 segmenter "
                   "threads, wall clock)."]
    lines += ["", "Notes:", "", *specific, *general]
    update_section(args.section, "\n".join(lines))
    print(f"updated docs/RESULTS.md: {args.section}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
