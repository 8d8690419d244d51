"""Which ripe fruit the pick model turned down, and on what: the harvest loop of `p2ag eval harvest` on
TUNING plants; for every plant that lost a ripe reachable fruit as ``rejected_by_pick_model``, the last look's
map fruit that were candidates (labelled ripe, through the gate, reachable, not blocked) with a pick
probability under the model's threshold, with the model's features.

    .venv/bin/python benchmarks/diag_pick_rejections.py [--seed 200] [--plants 100] [--depth ideal]

Prints one block per such plant and, at the end, which of ``margin_m``'s three parts (clearance, reach margin,
radius over the gripper's smallest) was the smallest for each. Refuses held-out plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from p2ag.decision.pick import GRASP_RADIUS_RANGE_M, resolve_pick_model  # noqa: E402
from p2ag.evaluation.trial import run_trial  # noqa: E402
from p2ag.sim.config import HarvestConfig, sim_pipeline  # noqa: E402
from seeds import held_out  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=100)
    ap.add_argument("--depth", default="ideal", help="ideal or stereo")
    a = ap.parse_args()
    seeds = range(a.seed, a.seed + a.plants)
    if held_out(a.seed, a.plants):
        sys.exit("diag_pick_rejections: error: held-out plants are not for diagnosis")
    model = resolve_pick_model(None)
    pipe = sim_pipeline()
    cfg = HarvestConfig(depth_mode=a.depth)
    why: collections.Counter = collections.Counter()
    lost = 0
    for s in seeds:
        last: dict = {}
        trial = run_trial(s, model, "pipeline", cfg, mode="map", pipeline=pipe,
                          on_look=lambda cycle, look, choice: last.update(lc=(look, choice)))
        rej = [fid for fid, reason in trial.loss_by_fruit.items() if reason == "rejected_by_pick_model"]
        if not rej or "lc" not in last:
            continue
        lost += len(rej)
        look, choice = last["lc"]
        d = choice.decision
        print(f"plant {s}: {len(rej)} ripe reachable fruit lost as rejected_by_pick_model", flush=True)
        for f in look.semantic_map.fruits():
            p, g = d.probabilities.get(f.id), d.grasps.get(f.id)
            if f.label != "ripe" or f.id in d.gated or g is None or not g.reachable or f.id in d.blocked or p is None \
                    or p >= model.threshold:
                continue
            x = d.features[f.id]
            parts = {"clearance": x["clearance_m"], "reach margin": x["reach_margin_m"],
                     "radius over the smallest": x["radius_m"] - GRASP_RADIUS_RANGE_M[0]}
            least = min(parts, key=parts.get)
            why[least] += 1
            print(f"   map fruit {f.id}: p {p:.3f}; " + ", ".join(f"{k} {v:.4f}" for k, v in x.items()) + f"; smallest part: {least}")
    print(f"\n{lost} fruit lost as rejected_by_pick_model on plants {a.seed}..{a.seed + a.plants - 1} ({a.depth});"
          f" candidates under the threshold on those plants' last looks, by margin_m's smallest part: {dict(why)}")


if __name__ == "__main__":
    main()
