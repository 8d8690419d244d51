"""Where the ripe fruit went: `p2ag eval harvest` on plants outside every training and tuning seed,
with the loss breakdown (`harvest.losses`) of the map loop and the direct baseline, then the
section "Harvest: where the ripe fruit went" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_harvest_losses.py [--seed 4000] [--plants 20] [--depth ideal stereo]
        [--before LABEL=FILE ...] [--from-json]

Seeds: harvest evaluation plants are seeds 0..19 (the project's tuning plants, the other section)
and, here, 4000..4019 by default (never used for training or tuning). The pick models were trained
on seeds 1000..1059, the camera-calibrated classifier on simulated views of other plants
(benchmarks/train_simcam_classifier.py); the policy was tuned on seeds 0..19, 200..239 and 2000..2029.
`--before LABEL=FILE` adds a row from an earlier report of the same plants (e.g. the code before a
change, run from its own checkout), so that the table shows before and after.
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

from p2ag.evaluation.harvest_metrics import LOSS_REASONS as REASONS  # noqa: E402


def pct(v):
    return "-" if v is None else f"{100 * v:.0f} %"


def rows_of(label: str, rep: dict) -> list[str]:
    out = []
    for policy, h in (("map loop", rep["harvest"]), ("direct baseline", rep.get("baseline_direct"))):
        if not h:
            continue
        losses = h.get("losses") or {}
        lost = " | ".join(str(losses.get(k, "-")) for k in REASONS)
        kinds = h.get("wrong_pick_kinds")
        wrong = f"{h['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in kinds.items())})" if kinds else "")
        out.append(f"| {label} | {rep['depth']} | {policy} | {pct(h['success_rate'])} ({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | "
                   f"{h['attempts']} | {wrong} | {h['knocked_off']} | {lost} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=4000)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--depth", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--before", nargs="*", default=[], help="LABEL=FILE: earlier eval-harvest reports of the same plants")
    ap.add_argument("--from-json", action="store_true", help="only rebuild the section from out/bench/losses_*.json")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    from p2ag.commands.evaluate import run_eval_harvest

    reports = []
    for spec in args.before:
        label, _, path = spec.partition("=")
        reports.append((label, json.loads(Path(path).read_text())))
    for depth in args.depth:
        path = OUT / f"losses_{depth}_{args.seed}.json"
        if not args.from_json:
            t = time.perf_counter()
            print(f"eval harvest: {depth} depth, seeds {args.seed}..{args.seed + args.plants - 1}", flush=True)
            run_eval_harvest(path, args.plants, args.seed, depth, "pipeline", "default", baseline=True)
            print(f"  {time.perf_counter() - t:.0f} s", flush=True)
        if path.exists():
            reports.append(("now", json.loads(path.read_text())))
    lines = [machine_line(), "",
             f"`benchmarks/bench_harvest_losses.py`: `p2ag eval harvest --plants {args.plants} --seed {args.seed}` (plants "
             f"{args.seed}..{args.seed + args.plants - 1}, used for nothing else), the shipped pipeline (YOLACT + the classifier "
             "calibrated for the simulated camera) and pick model. For every ripe reachable fruit that was not picked, the "
             "first reason it was lost (`harvest.losses`, docs/FORMATS.md); the reasons add up to ripe reachable - picked.", "",
             "| version | depth | policy | success (picked / ripe reachable) | attempts | wrong picks | knocked off | "
             + " | ".join(REASONS) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(REASONS)]
    for label, rep in reports:
        lines += rows_of(label, rep)
    lines += ["", "Notes:", "",
              "- *before*: the code at commit 31ca49f (this harvest layer with the loss breakdown, before the policy "
              "changes, the camera-calibrated classifier and the refitted pick models), scored by the current oracle "
              "(`out/bench/before_losses_*.json`, run from a checkout of that commit with `src/p2ag/sim/oracle.py` and "
              "`src/p2ag/decision/grasp.py` of this one). *95bcb02*: the policy changes, the camera-calibrated classifier and "
              "the refitted pick models, with the arm still interpolating its joints between the pre-grasp and grasp "
              "solutions (`out/bench/s1_losses_*.json`). *now*: this commit: the approach and the pull are straight tool "
              "lines (IK every centimetre, halved near a singularity), a line the arm cannot follow without changing its "
              "configuration is refused, and the arm's links may go below the deck's height in front of the mobile base "
              "(the old rule, no link below the deck's height anywhere, made the IK jump configurations on the way to "
              "low fruit); the segmenter is YOLACT stage 5 (src/p2ag/models/yolact_tomato.md).",
              "- *wrong picks* in brackets: what the target really was (`wrong_pick_kinds`): a half-ripe fruit the "
              "classifier called ripe, or a ripe fruit the oracle counts out of reach / too big for the gripper.",
              "- *wrong picks*: attempts on a fruit that is not ripe reachable (including ripe fruit that the ground truth "
              "counts as out of reach or too big for the gripper, which the arm may still pick); *knocked off*: other "
              "fruit that came off during an attempt.",
              "- `not_detected` is judged on the last look (the one that ended the plant with \"no pick\"): no predicted "
              "mask lay mostly on the fruit in any of the views.",
              "- The simulator draws a fruit's colour from its class's hue distribution measured on Laboro photos "
              "(`p2ag.sim.plant.LABORO_HSV`: ripe 10.3 +- 4.9, half-ripe 19.5 +- 6.7 OpenCV hue units); the two overlap, "
              "so some ripe fruit look half-ripe to any colour classifier: that share of `labelled_not_ripe` is the "
              "price of never picking a half-ripe fruit."]
    update_section("Harvest: where the ripe fruit went", "\n".join(lines))
    print("updated docs/RESULTS.md: Harvest: where the ripe fruit went")
    return 0


if __name__ == "__main__":
    sys.exit(main())
