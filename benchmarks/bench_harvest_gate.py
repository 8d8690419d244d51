"""Every ripe fruit and nothing else: `p2ag eval harvest` with the pick gate, the confirming look and
the cone of approaches, with the loss breakdown, `wrong_pick_kinds` and the map's precision/recall;
then the section "Harvest: wrong picks, the pick gate and the confirming look" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_harvest_gate.py [--seed 4000] [--plants 20] [--depth ideal stereo]
        [--report LABEL:SET=FILE ...]

Without `--report`, runs `p2ag eval harvest --plants N --seed SEED --depth D --no-baseline` for each
depth (held-out plants 4000..4019 by default: never used for training or tuning) into
out/bench/gate_{depth}_{seed}.json and tabulates them. `--report LABEL:SET=FILE` tabulates an
existing report instead (SET says which plants: e.g. `before:tuning=out/bench/before_tune_ideal_200.json`).
The gate was chosen on tuning plants 200..219 (first looks, benchmarks/bench_harvest_map.py's cache).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT, REASONS as LOSS_REASONS, pct  # noqa: E402  (sets MUJOCO_GL too)
from results_md import machine_line, update_section  # noqa: E402


def row(label: str, plants: str, rep: dict) -> str:
    h = rep["harvest"]
    losses = h.get("losses") or {}
    kinds = h.get("wrong_pick_kinds") or {}
    wrong = f"{h['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in kinds.items())})" if kinds else "")
    m = rep["map"]
    return (f"| {label} | {plants} {rep['seed']}..{rep['seed'] + rep['plants'] - 1} | {rep['depth']} | {pct(h['success_rate'])} "
            f"({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['attempts']} | {wrong} | {h['knocked_off']} | "
            f"{m['precision']:.3f} / {m['recall']:.3f} | " + " | ".join(str(losses.get(k, "-")) for k in LOSS_REASONS) +
            f" | {rep['wall_s']:.0f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=4000)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--depth", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--report", nargs="*", default=[], help="LABEL:SET=FILE: tabulate this eval-harvest report")
    ap.add_argument("--section", help="write the table (no notes) into this section of docs/RESULTS.md instead")
    ap.add_argument("--note", action="append", default=[], help="with --section: a note under the table (repeatable)")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    reports = []
    for spec in args.report:
        head, _, path = spec.partition("=")
        label, _, plants = head.partition(":")
        reports.append((label, plants or "plants", json.loads(Path(path).read_text())))
    if not args.report:
        from p2ag.commands.evaluate import run_eval_harvest

        for depth in args.depth:
            path = OUT / f"gate_{depth}_{args.seed}.json"
            t = time.perf_counter()
            print(f"eval harvest: {depth} depth, seeds {args.seed}..{args.seed + args.plants - 1}", flush=True)
            run_eval_harvest(path, args.plants, args.seed, depth, "pipeline", "default", baseline=False)
            print(f"  {time.perf_counter() - t:.0f} s", flush=True)
            reports.append(("now", "held-out", json.loads(path.read_text())))
    lines = [machine_line() + " The 2 cores were shared with other jobs (load average about 15): wall times are pessimistic.", "",
             "`benchmarks/bench_harvest_gate.py`: `p2ag eval harvest --plants 20 --no-baseline`, the shipped pipeline (YOLACT + "
             "the classifier calibrated for the simulated camera) and pick model, with the pick gate "
             "(`p2ag.decision.pick.PickGate`), the confirming look before each grasp (`p2ag.harvest.confirm`) and the cone "
             "of approaches. Tuning plants 200..219 (the gate was chosen on their first looks); held-out plants "
             "4000..4019 (used for nothing else). Losses: the first reason each ripe reachable fruit was not picked "
             "(`harvest.losses`, docs/FORMATS.md).", "",
             "| version | plants | depth | success (picked / ripe reachable) | attempts | wrong picks | knocked off | "
             "map precision / recall | " + " | ".join(LOSS_REASONS) + " | wall (s) |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(LOSS_REASONS) + "---|"]
    lines += [row(label, plants, rep) for label, plants, rep in reports]
    if args.section:
        # the direct baseline (one look from the centre, nearest fruit labelled ripe) of reports that ran it
        for label, plants, rep in reports:
            b = rep.get("baseline_direct")
            if b:
                kinds = b.get("wrong_pick_kinds") or {}
                wrong = f"{b['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in kinds.items())})" if kinds else "")
                lines.append(f"| {label}: direct baseline | {plants} {rep['seed']}..{rep['seed'] + rep['plants'] - 1} | {rep['depth']} | "
                             f"{pct(b['success_rate'])} ({b['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {b['attempts']} | "
                             f"{wrong} | {b['knocked_off']} | - | " + " | ".join(str((b.get('losses') or {}).get(k, '-'))
                                                                               for k in LOSS_REASONS) + " | - |")
        lines[0] = machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written."
        lines += ["", *[f"- {n}" for n in args.note]] if args.note else []
        update_section(args.section, "\n".join(lines))
        print(f"updated docs/RESULTS.md: {args.section}")
        return 0
    lines += ["", "Notes:", "",
              "- *before (c1edf3b)*: the code before issue 19's changes. On the held-out plants 4000..4019 the same code's "
              "figures are the rows *now* of the section \"Harvest: where the ripe fruit went\" (ideal 73 % (35 / 48), "
              "6 wrong picks, all half-ripe; stereo 67 % (32 / 48), 11 wrong picks: 6 half-ripe, 5 on no fruit).",
              "- *gate only*: the map changes and the pick gate, without the confirming look and the cone of approaches.",
              "- *gate 0.90 / 0.80* (fused / least-ripe view ripe probability): chosen on the first looks of the tuning "
              "plants, where it stops every half-ripe fruit labelled ripe. Later looks (after picks) can still show one "
              "above it. On the held-out plants it cost most of the harvest (`below_ripeness_gate`).",
              "- *gate 0.70 / 0.50* (the shipped default, src/p2ag/models/pick_MODEL_CARD.md): chosen on the tuning "
              "plants with the whole loop; the held-out rows with it were run after it was chosen.",
              "- *ripe reachable* is the oracle's: the arm reaches one of the approaches the planner would try. The cone "
              "of approaches adds candidates, so rows with it may count more fruit as reachable.",
              "- Wall times: the tuning rows ran on a machine shared with other jobs (load average 15 to 20: about 18 min "
              "per run, against about 4 min alone); the held-out rows at a load average of 1 to 3."]
    update_section("Harvest: wrong picks, the pick gate and the confirming look", "\n".join(lines))
    print("updated docs/RESULTS.md: Harvest: wrong picks, the pick gate and the confirming look")
    return 0


if __name__ == "__main__":
    sys.exit(main())
