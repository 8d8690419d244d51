"""Crowded trusses: the pick order (a ripe fruit in another's way goes first), what
`no_clear_approach` costs, phantom targets, and the cycle time with the confirming look; then the
section "Harvest: pick order in crowded trusses and cycle time" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_harvest_order.py [--seed 200] [--plants 20] [--depth ideal stereo]
        [--report LABEL=FILE ...] [--bench-plants 3] [--bench-repeats 5] [--no-harvest] [--no-bench]

Harvest: `p2ag eval harvest --plants N --seed SEED --depth D --no-baseline` with the shipped
pipeline and pick model, on the TUNING plants 200..219 by default (the pick gate was chosen on
them); held-out plants are not run here. While it runs, every decision of the map policy is
counted (how many planned picks were of a fruit in a crowded fruit's way, how many candidates were crowded, how many blocked with
a blocker that may not be picked) by wrapping the policy's `decide`: instrumentation only, the
decisions are the same. `--report LABEL=FILE` adds an earlier report of the same plants (the code
before the change, run from its own checkout) as a row.

Cycle time: `p2ag bench` (four saved views of each of `--bench-plants` tuning plants, then
`--bench-repeats` timed repetitions of perception, fusion, decision and the confirming look's
close-up), with the load average and the process's CPU time over its wall time, since the machine
is shared.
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

SECTION = "Harvest: pick order in crowded trusses and cycle time"


NOTES = [
    "*before (6382f2c)*: the code before this change (the pick gate 0.70 / 0.50, the confirming look and the cone of "
    "approaches of the section \"Harvest: wrong picks, the pick gate and the confirming look\"), run from its own "
    "checkout. *pick order*: the pick order alone (ideal depth only). *now*: the pick order; the clearance also counts "
    "the held target pulled straight back along the approach (`GraspConfig.carry_target`: a fruit toward the arm nearer "
    "the pull's line than the two radii blocks the approach); and the close-up's radius (the confirming look widens the "
    "fingers to the radius it measures when it is more than 3 mm larger than the map's, never narrows them, drops a "
    "fruit it shows too big, and the loop checks the corridor again).",
    "`no_clear_approach` cost nothing on these plants before (0 in both depth modes, with the cone of approaches) and "
    "nothing after. 4 to 6 of the 25 to 28 planned picks were of a fruit in a crowded fruit's way; the order changed no outcome alone (ideal: the same "
    "24 / 35). The two other changes trade single fruit: ideal lost 2 and gained 1 (plant 205: the pull made another "
    "approach the best one, and the close-up along it saw no fruit where the map had one, so the target was dropped; "
    "plant 210: a fruit whose only corridors were within 3 mm of an unripe neighbour, which the map could not free, was "
    "taken from above and the neighbour came off), stereo gained 2 and lost 1, and knock-offs went from 0 + 2 to 1 + 0 "
    "(ideal + stereo). At 20 plants, differences of a fruit or two are noise.",
    "Found with `--diagnose SEED ...` (the oracle names what stood in the way and what each target was): on plant 202 "
    "(stereo) the pull of a 1.6 cm fruit knocked off a 1.3 cm ripe neighbour 3.3 cm away, toward the arm and below, "
    "which the map had 1.15 cm clear of the fingers and palm; with the pull counted, the fruit is taken from above and "
    "the neighbour stays. On plant 209 (stereo) the map had a fruit of 3.2 cm radius at 1.8 cm: the fingers opened too "
    "narrow and pushed it off; the close-up measured 3.0 cm. There a second fruit measured 1.7 cm in the close-up for "
    "3.3 cm: a close-up radius only ever widens the fingers.",
    "Cycle time: the target (<= 0.35 s median for the four-view cycle plus the confirming look) is missed on this "
    "machine, and not only because of the other jobs: the CPU row (one thread) alone is about three times over it. "
    "Segmentation costs most, then classification and fusion. The section \"Map, decision and harvest\" (2026-12-15, "
    "a quieter machine, wall clock, 2 threads) had the four-view cycle at 249 ms with classification 48 ms and fusion "
    "45 ms: those two stages grew most since; which change made them grow was not measured here.",
    "Phantom targets: *wrong picks* in brackets give what each wrong pick's target really was (`wrong_pick_kinds`); "
    "`no_fruit` would be an attempt on empty space or a non-fruit.",
    "`no_clear_approach` is a fruit whose corridor stays blocked by map fruit that were not picked first (not ripe, "
    "stopped by the gate, below the threshold): the arm never pushes through a fruit.",
]


class DecisionCounter:
    """Wraps ``p2ag.harvest.policy.decide`` and counts what the pick order did."""

    def __init__(self) -> None:
        self.decisions = self.picks = self.reordered = self.crowded = self.stuck = 0

    def install(self) -> None:
        import p2ag.harvest.policy as policy

        inner = policy.decide

        def counted(*args, **kwargs):
            dec = inner(*args, **kwargs)
            self.decisions += 1
            self.picks += int(dec.plan.pick)
            self.reordered += int(dec.plan.pick and dec.plan.reason.startswith("in the way of"))
            self.crowded += len(dec.crowded)
            self.stuck += sum(k in dec.blocked and not c.freeable for k, c in dec.crowded.items())
            return dec

        policy.decide = counted

    def to_json(self) -> dict[str, int]:
        return {"decisions": self.decisions, "planned_picks": self.picks, "reordered_picks": self.reordered,
                "crowded_candidates": self.crowded, "blocked_by_unpickable": self.stuck}


def diagnose(seeds: list[int], depth: str) -> list[dict]:
    """Rerun ``seeds`` (map loop) and, for every ripe reachable fruit lost as ``no_clear_approach``
    and every attempt, say with the oracle what stood in the way (the blockers' true classes, or
    ``none``: a map fruit that stands for no true fruit) and what each target really was. For the
    report only; the loop never sees this."""
    from p2ag.decision.pick import resolve_pick_model
    from p2ag.evaluation.trial import run_trial
    from p2ag.sim.oracle import match_to_gt
    from p2ag.sim.config import HarvestConfig, sim_pipeline

    model, pipe, cfg = resolve_pick_model("default"), sim_pipeline(), HarvestConfig(depth_mode=depth)
    out = []
    for s in seeds:
        looks: list = []
        records: list = []
        trial = run_trial(s, model, "pipeline", cfg, mode="map", pipeline=pipe, on_look=lambda c, lk, ch: looks.append((lk, ch)),
                          on_cycle=records.append)
        gt = trial.gt

        def true_of(fruits, fid):
            m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
            by_map = {fruits[i].id: gt[j] for i, j, _ in m.pairs}
            g = by_map.get(fid)
            return "none" if g is None else f"{g.cls}#{g.id}"

        look, choice = looks[-1]
        fruits = look.semantic_map.fruits()
        m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
        map_of = {gt[j].id: fruits[i].id for i, j, _ in m.pairs}
        dec = choice.decision
        for fid, why in trial.loss_by_fruit.items():
            if why != "no_clear_approach":
                continue
            mid = map_of.get(fid)
            crowd = dec.crowded.get(mid) if dec is not None and mid is not None else None
            g = dec.grasps.get(mid) if dec is not None and mid is not None else None
            out.append({"seed": s, "fruit": fid, "map_id": mid, "reachable_plan": None if g is None else bool(g.reachable),
                        "clearance_m": None if g is None else round(float(g.clearance_m), 4),
                        "blockers": [] if crowd is None else [true_of(fruits, b) for b in crowd.blockers],
                        "freeable": None if crowd is None else crowd.freeable})
        for (lk, ch), rec in zip(looks, records):
            if ch.plan.pick:
                out.append({"seed": s, "attempt_on": true_of(lk.semantic_map.fruits(), ch.plan.fruit_id),
                            "reason": ch.plan.reason, "confirm": rec.confirm, "outcome": rec.outcome,
                            "dropped": rec.dropped})
    return out


def row(label: str, rep: dict) -> str:
    h = rep["harvest"]
    losses = h.get("losses") or {}
    kinds = h.get("wrong_pick_kinds") or {}
    wrong = f"{h['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in kinds.items())})" if kinds else "")
    order = rep.get("order") or {}
    moved = f"{order['reordered_picks']} of {order['planned_picks']}" if order else "-"
    lost = sum(int(losses.get(k, 0)) for k in LOSS_REASONS)
    adds = "yes" if lost == rep["ripe_reachable"] - h["picked_ripe_reachable"] else f"NO ({lost})"
    return (f"| {label} | tuning {rep['seed']}..{rep['seed'] + rep['plants'] - 1} | {rep['depth']} | {pct(h['success_rate'])} "
            f"({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['attempts']} | {wrong} | {h['knocked_off']} | "
            f"{moved} | " + " | ".join(str(losses.get(k, "-")) for k in LOSS_REASONS) + f" | {adds} | {rep['wall_s']:.0f} |")


def bench(plants: int, repeats: int, seed: int) -> dict:
    """`p2ag bench` twice: as shipped (wall clock, 2 segmenter threads), then with one segmenter
    thread and every ``time.perf_counter`` reading the process's CPU time instead: the CPU cost of
    a cycle, which the other jobs on a shared machine do not inflate (on one free core it is the
    wall time)."""
    from p2ag.commands.bench import run_bench

    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    rep = run_bench(OUT / "order_bench_cycle.json", plants, repeats, seed, "ideal")
    rep["wall_s"] = time.perf_counter() - t0
    rep["cpu_s"] = time.process_time() - c0
    rep["load_average"] = [round(load0, 1), round(os.getloadavg()[0], 1)]
    wall_clock = time.perf_counter
    time.perf_counter = time.process_time  # every stage timer of the run now reads CPU seconds
    try:
        cpu = run_bench(OUT / "order_bench_cycle_cpu.json", plants, repeats, seed, "ideal", threads=1)
    finally:
        time.perf_counter = wall_clock
    rep["cpu_one_thread"] = {k: cpu[k] for k in ("stage_ms_median", "cycle_ms_median", "cycle_ms_p90",
                                                  "cycle_with_confirming_look_ms_median", "cycle_with_confirming_look_ms_p90")}
    rep["load_average"].append(round(os.getloadavg()[0], 1))
    (OUT / "order_bench_cycle.json").write_text(json.dumps(rep, indent=1))
    return rep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--depth", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--report", nargs="*", default=[], help="LABEL=FILE: an earlier eval-harvest report of the same plants")
    ap.add_argument("--bench-plants", type=int, default=3)
    ap.add_argument("--bench-repeats", type=int, default=5)
    ap.add_argument("--no-harvest", action="store_true", help="tabulate the cached out/bench/order_*.json, run no harvest")
    ap.add_argument("--no-bench", action="store_true", help="reuse out/bench/order_bench_cycle.json")
    ap.add_argument("--label", default="now", help="the row label of this run's reports")
    ap.add_argument("--diagnose", nargs="*", type=int, default=None, metavar="SEED",
                    help="only rerun these plants and print what blocked each no_clear_approach fruit (first --depth)")
    args = ap.parse_args()
    if args.diagnose is not None:
        for rec in diagnose(args.diagnose, args.depth[0]):
            print(json.dumps(rec))
        return 0
    if args.seed < 4020 and args.seed + args.plants > 4000:
        print("plants 4000..4019 are held out; this script runs tuning plants only", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    reports = []
    for spec in args.report:
        label, _, path = spec.partition("=")
        reports.append((label, json.loads(Path(path).read_text())))
    for depth in args.depth:
        path = OUT / f"order_{depth}_{args.seed}.json"
        if not args.no_harvest:
            from p2ag.commands.evaluate import run_eval_harvest

            counter = DecisionCounter()
            counter.install()
            t = time.perf_counter()
            print(f"eval harvest: {depth} depth, tuning seeds {args.seed}..{args.seed + args.plants - 1}", flush=True)
            rep = run_eval_harvest(path, args.plants, args.seed, depth, "pipeline", "default", baseline=False)
            rep["order"] = counter.to_json()
            path.write_text(json.dumps(rep, indent=1))
            print(f"  {time.perf_counter() - t:.0f} s, {rep['order']}", flush=True)
        if path.exists():
            reports.append((args.label, json.loads(path.read_text())))
    b = None
    bench_path = OUT / "order_bench_cycle.json"
    if not args.no_bench:
        b = bench(args.bench_plants, args.bench_repeats, args.seed)
    elif bench_path.exists():
        b = json.loads(bench_path.read_text())

    lines = [machine_line() + " The 2 cores were shared with other jobs: wall times are pessimistic.", "",
             "`benchmarks/bench_harvest_order.py`: `p2ag eval harvest --no-baseline` on the TUNING plants (the pick gate "
             "was chosen on them; no held-out plants here), the shipped pipeline (YOLACT + the classifier calibrated for the "
             "simulated camera) and pick model, the pick gate, the confirming look and the cone of approaches. *pick "
             "order*: among the fruit over the pick threshold, one within 1 cm of a crowded ripe fruit's approach "
             "corridor goes first (`p2ag.decision.order`); the map is rebuilt from four fresh views after every pick. "
             "*in the way*: planned picks of a fruit within 1 cm of a crowded ripe fruit's corridor (first because of that, "
             "or the most probable fruit anyway). Losses: the first "
             "reason each ripe reachable fruit was not picked (`harvest.losses`, docs/FORMATS.md); *adds up*: they sum "
             "to ripe reachable - picked.", "",
             "| version | plants | depth | success (picked / ripe reachable) | attempts | wrong picks | knocked off | "
             "in the way | " + " | ".join(LOSS_REASONS) + " | adds up | wall (s) |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(LOSS_REASONS) + "---|---|"]
    lines += [row(label, rep) for label, rep in reports]
    lines += ["", "Notes:", ""] + [f"- {n}" for n in NOTES]
    if b is not None:
        s = b["stage_ms_median"]
        lines += ["", f"`p2ag bench --plants {b['plants']} --repeats {b['repeats']} --seed {args.seed}` (tuning plants, saved "
                  f"{b['image_size'][0]}x{b['image_size'][1]} ideal-depth views, {b['segmenter']}, {b['threads']} threads): "
                  "median milliseconds. The load average was "
                  f"{b['load_average'][0]} at the start and {b['load_average'][1]} at the end; the process got "
                  f"{b['cpu_s']:.0f} s of CPU in {b['wall_s']:.0f} s of wall time (rendering the views included).", "",
                  "| segmentation | classification | measurement | fusion | decision | confirming look | four-view cycle "
                  "(median / p90) | cycle + confirming look (median / p90) | target |",
                  "|---|---|---|---|---|---|---|---|---|",
                  f"| {s['segmentation']:.1f} | {s['classification']:.1f} | {s['measurement']:.1f} | {s['fusion']:.1f} | "
                  f"{s['decision']:.1f} | {s['confirming_look']:.1f} | {b['cycle_ms_median']:.0f} / {b['cycle_ms_p90']:.0f} | "
                  f"{b['cycle_with_confirming_look_ms_median']:.0f} / {b['cycle_with_confirming_look_ms_p90']:.0f} | "
                  f"<= 350 |"]
        cpu = b.get("cpu_one_thread")
        if cpu:
            c = cpu["stage_ms_median"]
            lines.append(f"| {c['segmentation']:.1f} | {c['classification']:.1f} | {c['measurement']:.1f} | {c['fusion']:.1f} | "
                         f"{c['decision']:.1f} | {c['confirming_look']:.1f} | {cpu['cycle_ms_median']:.0f} / {cpu['cycle_ms_p90']:.0f} | "
                         f"{cpu['cycle_with_confirming_look_ms_median']:.0f} / {cpu['cycle_with_confirming_look_ms_p90']:.0f} | "
                         "CPU ms, 1 thread |")
            lines += ["", "First row: wall-clock milliseconds as `p2ag bench` reports them (2 segmenter threads), inflated by "
                      "the other jobs. Second row: the same run with one segmenter thread and every timer reading the "
                      "process's CPU time (`time.process_time`): less inflated by the other jobs than wall time, but not "
                      "free of them (the cores' caches are shared; the load average was "
                      f"{b['load_average'][-1]} after it). Over the CPU row, segmentation takes "
                      f"{100 * c['segmentation'] / cpu['cycle_with_confirming_look_ms_median']:.0f} % of the cycle with the "
                      f"confirming look, classification {100 * c['classification'] / cpu['cycle_with_confirming_look_ms_median']:.0f} %, "
                      f"fusion {100 * c['fusion'] / cpu['cycle_with_confirming_look_ms_median']:.0f} %, the confirming look "
                      f"{100 * c['confirming_look'] / cpu['cycle_with_confirming_look_ms_median']:.0f} %."]
    update_section(SECTION, "\n".join(lines))
    print(f"updated docs/RESULTS.md: {SECTION}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
