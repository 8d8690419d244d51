"""Harvest tuning plants with a given pick gate and record, per plant, the losses, the wrong picks and
every target the confirming look dropped (with the true class of the fruit behind it): what
`p2ag eval harvest` aggregates, kept per plant so that the gate can be chosen on many tuning plants.

    .venv/bin/python benchmarks/bench_harvest_tuning.py --seed 200 --plants 60 --depth ideal \
        [--gate FUSED/VIEW] [--tag NAME]

Writes out/bench/tuning_{tag}_{depth}_{seed}_{plants}.json (plants already in it are not rerun) and prints
the totals. Tuning plants only: the script refuses the held-out 4000..4019 (and 6000.., 9600..).

    .venv/bin/python benchmarks/bench_harvest_tuning.py --rows LABEL=FILE ... --seed 200 --plants 30 [--section NAME]

tabulates existing files over the plants seed..seed+plants-1 that every file holds (one markdown row each),
and with --section writes the table into that section of docs/RESULTS.md (with --note lines under it).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import held_out  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "out" / "bench"


def totals(plants: dict, seeds: list[str]) -> dict:
    tot: collections.Counter = collections.Counter()
    losses: collections.Counter = collections.Counter()
    kinds: collections.Counter = collections.Counter()
    drops: collections.Counter = collections.Counter()
    for s in seeds:
        p = plants[s]
        for k in ("ripe_reachable", "picked", "attempts", "wrong_picks", "knocked_off"):
            tot[k] += p[k]
        losses.update({k: v for k, v in p["losses"].items() if v})
        kinds.update(p["wrong_pick_kinds"])
        for d in p["drops"]:
            drops["ripe reachable" if d["ripe_reachable"] else (d["cls"] or "no fruit")] += 1
        if p["map"]:
            tot.update({k: v for k, v in p["map"].items()})
    return {"tot": tot, "losses": losses, "kinds": kinds, "drops": drops}


def tabulate(args) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from results_md import machine_line, update_section

    files = []
    for spec in args.rows:
        label, _, path = spec.partition("=")
        files.append((label, json.loads(Path(path).read_text())["plants"]))
    seeds = [str(s) for s in range(args.seed, args.seed + args.plants) if all(str(s) in p for _, p in files)]
    lines = ["| version | plants | success (picked / ripe reachable) | attempts | wrong picks | knocked off | "
             "first-look map precision / recall | targets dropped at the confirming look (what they were) | losses (non-zero) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, plants in files:
        t = totals(plants, seeds)
        tot = t["tot"]
        rate = 100.0 * tot["picked"] / max(tot["ripe_reachable"], 1)
        wrong = f"{tot['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in t['kinds'].items())})" if t["kinds"] else "")
        drops = sum(t["drops"].values())
        dr = f"{drops}" + (f" ({', '.join(f'{v} {k}' for k, v in sorted(t['drops'].items()))})" if drops else "")
        lines.append(f"| {label} | tuning {seeds[0]}..{seeds[-1]} ({len(seeds)}) | {rate:.0f} % ({tot['picked']} / "
                     f"{tot['ripe_reachable']}) | {tot['attempts']} | {wrong} | {tot['knocked_off']} | "
                     f"{tot['n_matched'] / max(tot['n_map'], 1):.3f} / {tot['n_matched'] / max(tot['n_gt'], 1):.3f} | {dr} | "
                     + ", ".join(f"{k} {v}" for k, v in sorted(t["losses"].items())) + " |")
    body = "\n".join(lines)
    print(body)
    if args.section:
        head = (machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.\n\n"
                "`benchmarks/bench_harvest_tuning.py`: the map loop of `p2ag eval harvest` (ideal depth, the shipped "
                "pipeline and pick model) run plant by plant on tuning plants, with what the confirming look dropped "
                "and the true class of each dropped target.\n\n")
        update_section(args.section, head + body + ("\n\n" + "\n".join(f"- {n}" for n in args.note) if args.note else ""))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=60)
    ap.add_argument("--depth", default="ideal")
    ap.add_argument("--gate", default=None, help="FUSED/VIEW ripeness cuts of the pick gate (default: the shipped model's)")
    ap.add_argument("--tag", default="now")
    ap.add_argument("--rows", nargs="*", default=None, help="LABEL=FILE: tabulate these files instead of running")
    ap.add_argument("--section", default=None)
    ap.add_argument("--note", action="append", default=[])
    args = ap.parse_args()
    if args.rows is not None:
        return tabulate(args)
    if held_out(args.seed, args.plants):
        raise SystemExit("bench_harvest_tuning: held-out plants (benchmarks/seeds.py) are not for tuning")
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation.trial import run_trial
    from p2ag.io.atomic import write_json
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import nearest_gt_id

    model = default_pick_model()
    if args.gate:
        fused, view = (float(x) for x in args.gate.split("/"))
        model = dataclasses.replace(model, gate=dataclasses.replace(model.gate, min_p_ripe=fused, min_view_p_ripe=view))
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"tuning_{args.tag}_{args.depth}_{args.seed}_{args.plants}.json"
    done = json.loads(path.read_text()) if path.exists() else {"gate": model.gate.to_json(), "plants": {}}
    pipe = sim_pipeline()
    cfg = HarvestConfig(depth_mode=args.depth)
    for s in range(args.seed, args.seed + args.plants):
        if str(s) in done["plants"]:
            continue
        cycles = []
        trial = run_trial(s, model, "pipeline", cfg, mode="map", pipeline=pipe, on_cycle=cycles.append)
        gt = {g.id: g for g in trial.gt}
        drops = []
        for c in cycles:
            for d in c.dropped:
                gid = nearest_gt_id(d["center_base_m"], trial.gt)
                drops.append({"cycle": c.cycle, "reason": d["reason"], "gt": gid, "cls": gt[gid].cls if gid in gt else None,
                              "ripe_reachable": bool(gid in gt and gt[gid].ripe_reachable)})
        done["plants"][str(s)] = {"ripe_reachable": trial.ripe_reachable, "picked": trial.picked_ripe_reachable,
                                  "attempts": trial.attempts, "wrong_picks": trial.wrong_picks,
                                  "wrong_pick_kinds": trial.wrong_pick_counts, "knocked_off": trial.knocked_off,
                                  "losses": trial.losses, "loss_by_fruit": {str(k): v for k, v in trial.loss_by_fruit.items()},
                                  "drops": drops, "map": {k: trial.map[k] for k in ("n_map", "n_gt", "n_matched")} if trial.map else None}
        write_json(path, done)
        p = done["plants"][str(s)]
        print(f"plant {s}: {p['picked']}/{p['ripe_reachable']} wrong {p['wrong_picks']} losses {p['loss_by_fruit']} drops {drops}", flush=True)
    tot = collections.Counter()
    losses = collections.Counter()
    kinds = collections.Counter()
    for p in done["plants"].values():
        for k in ("ripe_reachable", "picked", "attempts", "wrong_picks", "knocked_off"):
            tot[k] += p[k]
        losses.update({k: v for k, v in p["losses"].items() if v})
        kinds.update(p["wrong_pick_kinds"])
    n = collections.Counter()
    for p in done["plants"].values():
        if p["map"]:
            n.update(p["map"])
    prec = n["n_matched"] / max(n["n_map"], 1)
    rec = n["n_matched"] / max(n["n_gt"], 1)
    print(f"{args.tag} {args.depth} map precision {prec:.3f} recall {rec:.3f}")
    print(f"{args.tag} {args.depth} {args.seed}..{args.seed + args.plants - 1}: picked {tot['picked']}/{tot['ripe_reachable']}, "
          f"attempts {tot['attempts']}, wrong {tot['wrong_picks']} {dict(kinds)}, knocked off {tot['knocked_off']}, losses {dict(losses)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
