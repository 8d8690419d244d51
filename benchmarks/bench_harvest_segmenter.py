"""The harvest loop with another YOLACT model than the shipped default (``p2ag eval harvest --model``), side by
side with the default on the same TUNING plants, then the section "Harvest: the EfficientNet-Lite0 segmenter in
the loop (tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_harvest_segmenter.py [--seed 200] [--plants 50] [--depth ideal]
        [--model src/p2ag/models/yolact_effl0.onnx]

Both runs in parallel, one process each (``p2ag eval harvest --no-baseline``, the shipped gate and pick model,
which were tuned on the default's masks). Reports: out/bench/harvest_segmenter_{default,MODEL}_SEED_DEPTH.json.
Refuses held-out plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from results_md import machine_line, update_section  # noqa: E402
from seeds import held_out  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SECTION = "Harvest: the EfficientNet-Lite0 segmenter in the loop (tuning plants)"


def row(name: str, rep: dict) -> str:
    h, m, d = rep["harvest"], rep["map"], rep["detection"]
    losses = ", ".join(f"{k} {v}" for k, v in h["losses"].items() if v)
    kinds = ", ".join(f"{v} {k}" for k, v in (h.get("wrong_pick_kinds") or {}).items())
    return (f"| {name} | {100 * h['success_rate']:.0f} % ({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['attempts']} | "
            f"{h['wrong_picks']}{f' ({kinds})' if kinds else ''} | {d['ripe_reachable_detected']} / {d['ripe_reachable']} | "
            f"{m['precision']:.3f} / {m['recall']:.3f} | {losses} | {rep['cycle_s']['total_median']:.2f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=50)
    ap.add_argument("--depth", default="ideal")
    ap.add_argument("--model", type=Path, default=ROOT / "src" / "p2ag" / "models" / "yolact_effl0.onnx")
    ap.add_argument("--from-json", action="store_true", help="only rewrite the section from the reports")
    args = ap.parse_args()
    if held_out(args.seed, args.plants):
        sys.exit(f"plants {args.seed}..{args.seed + args.plants - 1} include held-out plants (benchmarks/seeds.py)")
    runs = {"default": None, args.model.stem: args.model}
    paths = {n: OUT / f"harvest_segmenter_{n}_{args.seed}_{args.depth}.json" for n in runs}
    if not args.from_json:
        procs = []
        for n, model in runs.items():
            cmd = [sys.executable, "-m", "p2ag.cli", "eval", "harvest", "--plants", str(args.plants), "--seed", str(args.seed),
                   "--depth", args.depth, "--no-baseline", "--out", str(paths[n])] + ([] if model is None else ["--model", str(model)])
            procs.append(subprocess.Popen(cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}))
        if any(p.wait() for p in procs):
            sys.exit("an eval harvest run failed")
    reps = {n: json.loads(p.read_text()) for n, p in paths.items()}
    body = [machine_line(), "",
            f"`benchmarks/bench_harvest_segmenter.py --seed {args.seed} --plants {args.plants} --depth {args.depth}`: "
            f"`p2ag eval harvest --no-baseline` on TUNING plants {args.seed}..{args.seed + args.plants - 1} ({args.depth} depth), "
            f"with the shipped default segmenter and with `--model {args.model.relative_to(ROOT) if args.model.is_absolute() else args.model}`, "
            "the two runs side by side (one process each); the shipped gate and pick model, tuned on the default's masks. "
            "Detected: ripe reachable fruit in some view's segmentation (first look).", "",
            "| segmenter | success (picked / ripe reachable) | attempts | wrong picks | detected | map precision / recall | losses | cycle s (median) |",
            "|---|---|---|---|---|---|---|---|", *[row(n, r) for n, r in reps.items()]]
    update_section(SECTION, "\n".join(body))
    print("\n".join(body))
    return 0


if __name__ == "__main__":
    sys.exit(main())
