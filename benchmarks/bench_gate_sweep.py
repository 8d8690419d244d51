"""Choose the pick gate on tuning plants: `p2ag eval harvest` with the shipped pipeline and pick model,
the gate's two ripeness cuts (fused ripe probability / the least ripe view's) set to each pair given.

    .venv/bin/python benchmarks/bench_gate_sweep.py [--seed 200] [--plants 20] [--depth ideal stereo]
        [--gates 0.70/0.50 0.60/0.40 ...]

Tuning plants only (the script refuses a range that overlaps the held-out 4000..4019, 3000..3049 or 3500..3529).
Reports: out/bench/sweep_{depth}_{seed}_{plants}p_{fused}_{view}.json (a cell whose report exists is not rerun);
the table is printed, not written into docs/RESULTS.md (the choice is recorded in the pick model card).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import held_out  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "out" / "bench"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--depth", nargs="+", default=["ideal"])
    ap.add_argument("--gates", nargs="+", default=["0.70/0.50", "0.60/0.40", "0.50/0.30"])
    args = ap.parse_args()
    if held_out(args.seed, args.plants):
        raise SystemExit(f"bench_gate_sweep: plants {args.seed}..{args.seed + args.plants - 1} include held-out plants")
    OUT.mkdir(parents=True, exist_ok=True)
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation.harvest import evaluate_harvest
    from p2ag.io.atomic import write_json

    print("| gate (fused / view) | depth | success | wrong picks | knocked off | below_ripeness_gate | labelled_not_ripe |")
    print("|---|---|---|---|---|---|---|")
    for g in args.gates:
        fused, view = (float(x) for x in g.split("/"))
        for depth in args.depth:
            path = OUT / f"sweep_{depth}_{args.seed}_{args.plants}p_{fused:.2f}_{view:.2f}.json"
            if not path.exists():
                model = default_pick_model()
                model = dataclasses.replace(model, gate=dataclasses.replace(model.gate, min_p_ripe=fused, min_view_p_ripe=view))
                write_json(path, evaluate_harvest(args.plants, args.seed, depth, "pipeline", pick_model=model, baseline=False))
            rep = json.loads(path.read_text())
            h = rep["harvest"]
            print(f"| {fused:.2f} / {view:.2f} | {depth} | {100 * (h['success_rate'] or 0):.0f} % ({h['picked_ripe_reachable']} / "
                  f"{rep['ripe_reachable']}) | {h['wrong_picks']} {h['wrong_pick_kinds'] or ''} | {h['knocked_off']} | "
                  f"{h['losses']['below_ripeness_gate']} | {h['losses']['labelled_not_ripe']} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
