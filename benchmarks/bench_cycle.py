"""Map, decision and harvest: `p2ag eval harvest` (ideal and stereo depth, pipeline and gt
perception) and `p2ag bench` (per-stage cycle time), then the section "Map, decision and
harvest" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_cycle.py [--plants 20] [--seed 0] [--depth ideal stereo]
        [--perception pipeline gt] [--bench-plants 3] [--no-baseline] [--from-json]

The issue asks for 20 plants per depth mode; on 2 busy cores that takes a while (about 10 to
20 s per plant and mode with the baseline), so --plants sets N and the section says which N
was measured. Reports land in out/bench/harvest_{perception}_{depth}.json and
out/bench/bench_cycle.json; --from-json rebuilds the section from those files without rerunning.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

from results_md import machine_line, update_section  # noqa: E402


def fmt(v, nd=3, pct=False):
    if v is None or (isinstance(v, float) and v != v):
        return "-"
    if pct:
        return f"{100 * v:.1f} %"
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--depth", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--perception", nargs="+", default=["pipeline", "gt"])
    ap.add_argument("--bench-plants", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--from-json", action="store_true", help="only rebuild the RESULTS.md section from out/bench/*.json")
    ap.add_argument("--bench-only", action="store_true", help="rerun only `p2ag bench` (stage timings), keep the cached harvest reports")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    from p2ag.commands.bench import run_bench
    from p2ag.commands.evaluate import run_eval_harvest

    reports = {}
    for perc in args.perception:
        for depth in args.depth:
            path = OUT / f"harvest_{perc}_{depth}.json"
            if not (args.from_json or args.bench_only):
                t = time.perf_counter()
                print(f"eval harvest: {perc} perception, {depth} depth, {args.plants} plants", flush=True)
                run_eval_harvest(path, args.plants, args.seed, depth, perc, "default", baseline=not args.no_baseline)
                print(f"  {time.perf_counter() - t:.0f} s", flush=True)
    # every cached report goes in the table, not only the ones rerun now
    for perc in ("pipeline", "gt"):
        for depth in ("ideal", "noisy", "stereo"):
            path = OUT / f"harvest_{perc}_{depth}.json"
            if path.exists():
                reports[(perc, depth)] = json.loads(path.read_text())
    # the paper's pick model on the same plants (gt perception, first depth mode), for the comparison
    paper_path = OUT / f"harvest_gt_{args.depth[0]}_paper.json"
    if not (args.from_json or args.bench_only) and "gt" in args.perception:
        print(f"eval harvest: gt perception, {args.depth[0]} depth, paper pick model", flush=True)
        run_eval_harvest(paper_path, args.plants, args.seed, args.depth[0], "gt", "paper", baseline=False)
    if paper_path.exists():
        reports[("gt", args.depth[0] + ", paper model")] = json.loads(paper_path.read_text())
    bench_path = OUT / "bench_cycle.json"
    if not args.from_json:
        run_bench(bench_path, args.bench_plants, 5, args.seed, "ideal")
    bench = json.loads(bench_path.read_text()) if bench_path.exists() else None

    lines = [machine_line(), "",
             "`benchmarks/bench_cycle.py` (`p2ag eval harvest`, `p2ag bench`). Plants are seeds "
             f"{args.seed}.. of the procedural greenhouse; the pick models were trained on seeds 1000.. "
             "(`p2ag train pick`, see src/p2ag/models/pick_MODEL_CARD.md). Perception `pipeline` is `p2ag run`'s default "
             "segmenter + classifier as installed at measuring time (named per row); `gt` uses the renderer's masks "
             "and true labels, to separate mapping/decision errors from perception errors.", ""]
    if reports:
        lines += ["| perception | depth | plants | fruits | map precision | map recall | position error median / p90 (mm) | radius error median (mm) | label accuracy |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for (perc, depth), r in reports.items():
            m = r["map"]
            lines.append(f"| {r['perception']} | {depth} | {r['plants']} | {r['fruits_gt']} | {fmt(m['precision'])} | {fmt(m['recall'])} | "
                         f"{fmt(m['position_error_mm_median'], 1)} / {fmt(m['position_error_mm_p90'], 1)} | {fmt(m['radius_error_mm_median'], 1)} | {fmt(m['label_accuracy'])} |")
        lines += ["", "Harvest (`success rate` = fruit picked / ripe reachable fruit; a pick counts when the target is between the "
                  "fingers after the retreat and no other fruit came off). Baseline: one look from the centre, nearest fruit "
                  "labelled ripe, the paper's grasp formula on its surface point.", "",
                  "| perception | depth | pick model | pick-model accuracy / precision / recall | ripe reachable (pickable at start) | picked ripe reachable (all successes), map | attempts | knocked off | success rate, map | picked ripe reachable (all), baseline | attempts | knocked off | success rate, baseline | perception cycle median (s) | full cycle median (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for (perc, depth), r in reports.items():
            h, pm = r["harvest"], r["pick_model"]
            b = r.get("baseline_direct") or {"picked_ripe_reachable": "-", "successes": "-"}
            cand = pm.get("candidates") or {}
            lines.append(f"| {perc} | {depth} | {r['pick_model_name']} | {fmt(pm['accuracy'])} / {fmt(pm['precision'])} / {fmt(pm['recall'])} (n={pm['n']}; "
                         f"labelled-ripe only: {fmt(cand.get('accuracy'))}, n={cand.get('n', '-')}) | "
                         f"{r['ripe_reachable']} ({h.get('pickable_at_start', '-')}) | {h.get('picked_ripe_reachable', '-')} ({h['successes']}) | {h['attempts']} | {h['knocked_off']} | {fmt(h['success_rate'], pct=True)} | "
                         f"{b.get('picked_ripe_reachable', '-')} ({b.get('successes', '-')}) | {b.get('attempts', '-')} | {b.get('knocked_off', '-')} | {fmt(b.get('success_rate'), pct=True)} | "
                         f"{fmt(r['cycle_s']['perception_median'], 3)} | {fmt(r['cycle_s']['total_median'], 2)} |")
        lines += ["", "Perception cycle = the four views' segmentation + classification + measurement + map fusion + decision "
                  "(no rendering); full cycle adds rendering, IK and the physics of the pick (simulation cost, not robot time)."]
    if bench:
        s = bench["stage_ms_median"]
        lines += ["", f"`p2ag bench` on saved simulated frames ({bench['plants']} plants x 4 views, {bench['image_size'][0]}x{bench['image_size'][1]}, "
                  f"{bench['repeats']} repeats, segmenter {bench['segmenter']}, classifier {bench['classifier']}, {bench['threads']} threads): "
                  "median ms per four-view cycle", "",
                  "| segmentation | classification | measurement | fusion | decision | full cycle (median / p90) | confirming look | cycle + confirming look (median / p90) |",
                  "|---|---|---|---|---|---|---|---|",
                  f"| {s['segmentation']:.1f} | {s['classification']:.1f} | {s['measurement']:.1f} | {s['fusion']:.1f} | {s['decision']:.1f} | "
                  f"{bench['cycle_ms_median']:.0f} / {bench['cycle_ms_p90']:.0f} | {s.get('confirming_look', float('nan')):.1f} | "
                  f"{bench.get('cycle_with_confirming_look_ms_median', float('nan')):.0f} / {bench.get('cycle_with_confirming_look_ms_p90', float('nan')):.0f} |"]
    lines += ["", "Notes:", "",
              "- *ripe reachable*: true class ripe, the arm reaches the pre-grasp pose of its best true approach (or of another "
              "one the loop would try) and follows the straight line from there to the grasp pose, and the gripper can hold its size (12.5 to 50 mm radius). *pickable at start* adds: its approach is not "
              "blocked by other fruit at the start; a blocked fruit becomes pickable only when its neighbours go, so the "
              "success rate over ripe reachable fruit is bounded by the blocked share.",
              "- *wrong picks*: attempts on fruit that were not ripe reachable (some still succeed: a ripe fruit the IK check "
              "had called out of reach); *knocked off*: other fruit whose peduncle broke during the attempt.",
              "- The peduncle is modelled in `p2ag.sim.robot` (a spring-damper to the rest pose carrying the fruit's weight, "
              "breaking above 60 N per kg of fruit, 3 to 15 N); the fingers close with 15 N each. Leaves and stems do not "
              "collide in the simulator.",
              "- Map position error is between the fused sphere centre and the true ellipsoid centre; radius error against the "
              "mean semi-axis. Precision/recall count a map fruit as found when its centre lies within the true radius + 1 cm.",
              "- Since the table of 2026-12-14: the loop moved into `p2ag.harvest` (checked alone first, with the models "
              "of that time: pipeline/ideal 13/20 in 18 attempts, 1 knocked off, baseline 7/20, as before); then blocked "
              "fruit wait for their neighbours (their loss reads `no_clear_approach`), refused targets get their other "
              "approaches, the simulated camera got its calibrated classifier, YOLACT stage 4 and refitted pick models "
              "(pipeline/ideal 14/20, 1 knocked off; stereo 11/20); then the arm approaches and pulls along straight tool "
              "lines instead of interpolating its joints (which had swung the tool through the plant), with YOLACT stage 5. "
              "Held-out plants and the loss breakdown: section \"Harvest: where the ripe fruit went\".",
              "- Pick-model accuracy is over every map fruit of the first look (fruit not labelled ripe are gated to 0, which "
              "makes most of them easy negatives); `candidates` in the JSON reports the fruit labelled ripe alone."]
    update_section("Map, decision and harvest", "\n".join(lines))
    print("updated docs/RESULTS.md: Map, decision and harvest")
    return 0


if __name__ == "__main__":
    sys.exit(main())
