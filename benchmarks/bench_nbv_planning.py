"""What next-best-view planning costs per planned view (the issue's "<= 50 ms per chosen view on these
2 cores"), with and without the IK's early stop for stalled starts, then the section "Viewpoints: NBV
planning time" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_nbv_planning.py [--seed 6000] [--plants 6] [--foliage dense]

Each row is `p2ag bench --viewpoints nbv --max-views 8` (one live look per plant: the planner's CPU
time, its reach checks by IK included, rendering not). The `before` row sets the IK's stall rule off
(p2ag.sim.ik.STALL_ITERS huge), as the code was before it. Plants 6000.. are the held-out plants of
the viewpoint figures (the planner was tuned on 2200..2205). Reports: out/bench/nbv_planning_*.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

from results_md import machine_line, update_section  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=6000)
    ap.add_argument("--plants", type=int, default=6)
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--no-write", action="store_true", help="print the section, leave docs/RESULTS.md alone")
    ap.add_argument("--from-json", action="store_true", help="only rebuild the section from out/bench/nbv_planning_*.json")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    import p2ag.sim.ik as ik
    from p2ag.commands.bench import run_bench

    rows = []
    for label, stall in (("before (no early stop)", 10**9), ("now", ik.STALL_ITERS)):
        ik.STALL_ITERS = stall
        out = OUT / f"nbv_planning_{'before' if stall > 10**6 else 'now'}.json"
        if args.from_json:
            rep = json.loads(out.read_text())
        else:
            rep = run_bench(out, args.plants, 1, args.seed, "ideal", foliage=args.foliage, viewpoints="nbv", max_views=8)
        rows.append((label, rep))
        print(label, json.dumps({k: rep[k] for k in ("views_per_cycle_median", "planning_cpu_ms_per_planned_view_median",
                                                     "planning_cpu_ms_per_look_median", "cycle_ms_median")}), flush=True)
    load = os.getloadavg()[1]
    lines = [machine_line() + f" Load average {load:.1f} (5 min) when it finished; the figures are CPU times of the "
             "planning process, which a shared machine inflates.", "",
             f"`p2ag bench --viewpoints nbv --max-views 8 --foliage {args.foliage} --plants {args.plants} --seed {args.seed}` "
             "(held-out plants; one live look per plant, ideal depth). Planning = choosing each view after the first four: "
             "integrating the depth images into the occupancy grid, the fruit-zone weights, the expected gain of every "
             "candidate pose, and the arm's reach check by IK of the best ones.", "",
             "| IK | views per look (median) | planning CPU ms per planned view (median) | planning CPU ms per look (median) |",
             "|---|---|---|---|"]
    for label, rep in rows:
        per = rep["planning_cpu_ms_per_planned_view_median"]
        lines.append(f"| {label} | {rep['views_per_cycle_median']:g} | {'-' if per is None else f'{per:.0f}'} | "
                     f"{rep['planning_cpu_ms_per_look_median']:.0f} |")
    body = "\n".join(lines)
    print(body)
    if not args.no_write:
        update_section("Viewpoints: NBV planning time", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
