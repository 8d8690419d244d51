"""Why the harvest loop loses the fruit it detects on dense plants: every look of the map loop on
TUNING plants, every map fruit matched to the truth, with what the pick gate and the confirming
look made of it.

    .venv/bin/python benchmarks/diag_dense_harvest.py --seeds 2220 2244 2221 [--foliage dense]
        [--viewpoints nbv] [--max-views 8] [--tag NAME]

    .venv/bin/python benchmarks/diag_dense_harvest.py --seeds ... --rows LABEL=out/bench/diag_dense_TAG.json ...

prints a markdown table of such files (the plants every file holds). Writes out/bench/diag_dense_{tag}.json: per plant, the losses (``harvest.losses``), the wrong picks,
and for each cycle each map fruit near a true fruit: the true class, ripe reachable or not, the true
and mapped radius, the map label and fused p_ripe, the gate's verdict, the pick model's features and
probability, and each view's area,
visibility, score and p_ripe; the confirming look's drops and the targeted looks. Tuning plants only
(viewpoint tuning 2200..2249): the script refuses the held-out 6000.. (and 4000..4019, 9600..).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
OUT = Path(__file__).resolve().parents[1] / "out" / "bench"


def held_out(seed: int) -> bool:
    return any(lo <= seed < hi for lo, hi in ((4000, 4020), (6000, 6100), (9600, 9700)))


def fruit_row(f, gt_by_id, gid, dec, shares: dict | None = None) -> dict:
    g = gt_by_id.get(gid) if gid is not None else None
    return {"map_id": f.id, "gt": gid, "cls": None if g is None else g.cls, "ripe_reachable": bool(g and g.ripe_reachable),
            "share": None if g is None or shares is None else shares.get(g.id),
            "r_gt": None if g is None else round(g.radius, 4), "r_map": round(f.radius_m, 4),
            "off_cm": None if g is None else round(100 * float(np.linalg.norm(f.center_base_m - g.center)), 2),
            "label": f.label, "p_ripe": round(float(f.label_probs.get("ripe", 0.0)), 3), "n_views": f.n_views,
            "gate": None if dec is None else dec.gated.get(f.id), "blocked": None if dec is None else f.id in dec.blocked,
            "p_pick": None if dec is None else round(float(dec.probabilities.get(f.id, 0.0)), 3),
            "features": None if dec is None or f.id not in dec.features else {k: round(float(v), 4) for k, v in dec.features[f.id].items()},
            "views": {v: {"area": round(pv["area_px"]), "vis": None if pv["visibility"] is None else round(pv["visibility"], 3),
                          "score": round(pv["score"], 3), "dfrac": round(pv["valid_depth_frac"], 2),
                          "p_ripe": round(float(next(o.label_probs.get("ripe", 0.0) for o in f.observations if o.view == v)), 3)}
                      for v, pv in f.per_view.items()}}


def tabulate(rows: list[str], seeds: list[int]) -> str:
    """One markdown row per LABEL=FILE over the plants ``seeds`` that every file holds."""
    import collections

    files = []
    for spec in rows:
        label, _, name = spec.rpartition("=")  # the file is after the last "=" (a label may hold one)
        if not Path(name).is_file():
            raise SystemExit(f"diag_dense_harvest: {name}: no such diagnosis file")
        files.append((label, json.loads(Path(name).read_text())["plants"]))
    keep = [str(s) for s in seeds if all(str(s) in p for _, p in files)]
    out = ["| version | plants | harvest (picked / ripe reachable) | attempts | wrong picks | targeted looks (posed, helped) | "
           "confirming looks taken again from a clear pose | losses (non-zero) |", "|---|---|---|---|---|---|---|---|"]
    for label, plants in files:
        tot: collections.Counter = collections.Counter()
        losses: collections.Counter = collections.Counter()
        for s in keep:
            p = plants[s]
            for k in ("ripe_reachable", "picked", "attempts", "wrong_picks"):
                tot[k] += p[k]
            losses.update(p["loss_by_fruit"].values())
            for lk in p["looks"]:
                ex = lk.get("extra") or []
                tot["looks"] += len(ex)
                tot["posed"] += sum(i["view"] is not None for i in ex)
                tot["helped"] += sum(bool(i.get("helped")) for i in ex)
                tot["clear_confirm"] += int(bool(lk.get("confirm")) and bool(lk["confirm"].get("second_look")))
        out.append(f"| {label} | {', '.join(keep)} | {100 * tot['picked'] / max(tot['ripe_reachable'], 1):.0f} % ({tot['picked']} / "
                   f"{tot['ripe_reachable']}) | {tot['attempts']} | {tot['wrong_picks']} | {tot['looks']} ({tot['posed']}, {tot['helped']}) | "
                   f"{tot['clear_confirm']} | " + ", ".join(f"{k} {v}" for k, v in sorted(losses.items())) + " |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", type=int, required=True)
    ap.add_argument("--rows", nargs="*", default=None, help="LABEL=FILE: tabulate these diagnosis files instead of running")
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--viewpoints", default="nbv")
    ap.add_argument("--max-views", type=int, default=8)
    ap.add_argument("--tag", default="now")
    ap.add_argument("--pick-model", default=None, help="a pick model JSON file to use instead of the shipped default")
    ap.add_argument("--classifier", default=None, type=Path,
                    help="a ripeness model file to use instead of the simulated camera's shipped one")
    args = ap.parse_args()
    if args.rows is not None:
        print(tabulate(args.rows, args.seeds))
        return 0
    if any(held_out(s) for s in args.seeds):
        raise SystemExit("diag_dense_harvest: held-out plants (4000..4019, 6000.., 9600..) are not for diagnosis")
    from p2ag.decision.pick import PickModel, default_pick_model
    from p2ag.evaluation.trial import run_trial
    from p2ag.io.atomic import write_json
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import match_to_gt, nearest_gt_id
    from p2ag.sim.plant import generate_plant

    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"diag_dense_{args.tag}.json"
    done = json.loads(path.read_text()) if path.exists() else {"plants": {}}
    model = PickModel.load(args.pick_model) if args.pick_model else default_pick_model()
    if args.classifier is not None and not args.classifier.is_file():
        raise SystemExit(f"diag_dense_harvest: {args.classifier}: no such classifier file")
    pipe = sim_pipeline(classifier=args.classifier)
    cfg = HarvestConfig(foliage=args.foliage, viewpoints=args.viewpoints, max_views=args.max_views)
    for s in args.seeds:
        if str(s) in done["plants"]:
            continue
        looks: list[dict] = []
        cycles = []

        def on_cycle(rec):
            cycles.append(rec)

        # the scorer's truth at each cycle is what the loop saw; record the look then
        from p2ag.evaluation import trial as trial_mod

        orig = trial_mod.TrialScorer.on_choice

        def on_choice(self, cycle, look, choice):
            orig(self, cycle, look, choice)
            fruits = look.semantic_map.fruits()
            gt = self.gt
            gt_by_id = {g.id: g for g in gt}
            m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
            by_map = {i: gt[j].id for i, j, _ in m.pairs}
            shares = {fs.id: round(float(fs.coloured_share), 3) for fs in self.robot.hw.world.plant.fruits}
            rows = [fruit_row(f, gt_by_id, by_map.get(i, nearest_gt_id(f.center_base_m, gt)), choice.decision, shares)
                    for i, f in enumerate(fruits)]
            looks.append({"cycle": cycle, "n_views": len(look.captures), "target_gt": self.target_gt,
                          "extra": [i.to_json() for i in getattr(look, "inspections", [])], "fruits": rows})

        trial_mod.TrialScorer.on_choice = on_choice
        try:
            trial = run_trial(s, model, "pipeline", cfg, mode="map", pipeline=pipe, on_cycle=on_cycle)
        finally:
            trial_mod.TrialScorer.on_choice = orig
        share0 = {fs.id: round(float(fs.coloured_share), 3) for fs in generate_plant(s, foliage=cfg.foliage).fruits}
        for rec, lk in zip(cycles, looks):
            lk["dropped"] = [{**d, "gt": nearest_gt_id(np.asarray(d["center_base_m"]), trial.gt)} for d in rec.dropped]
            lk["confirm"] = rec.confirm
            lk["outcome"] = rec.outcome
        done["plants"][str(s)] = {"ripe_reachable": trial.ripe_reachable, "picked": trial.picked_ripe_reachable,
                                  "attempts": trial.attempts, "wrong_picks": trial.wrong_picks,
                                  "wrong_pick_kinds": trial.wrong_pick_counts,
                                  "loss_by_fruit": {str(k): v for k, v in trial.loss_by_fruit.items()},
                                  "rr_ids": trial.ripe_reachable_ids,
                                  "gt": {str(g.id): {"cls": g.cls, "r": round(g.radius, 4), "rr": g.ripe_reachable, "share": share0.get(g.id)} for g in trial.gt},
                                  "looks": looks}
        write_json(path, done)
        p = done["plants"][str(s)]
        print(f"plant {s}: {p['picked']}/{p['ripe_reachable']} wrong {p['wrong_picks']} {p['wrong_pick_kinds']} "
              f"losses {p['loss_by_fruit']}", flush=True)
    tot = {k: sum(p[k] for p in done["plants"].values()) for k in ("ripe_reachable", "picked", "attempts", "wrong_picks")}
    print("total", tot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
