"""Which of the gate's checks lost each ripe fruit: the harvest loop of `p2ag eval harvest` on TUNING plants (the
shipped pipeline, gate and pick model); for every ripe reachable fruit lost as ``labelled_not_ripe`` or
``below_ripeness_gate``, its true coloured share, the map fruit of the last look that stands for it, and the
checks of :class:`p2ag.decision.pick.PickGate` it fails.

    .venv/bin/python benchmarks/diag_gate_losses.py [--set dense-tuning] [--depth ideal] [--jobs 2]

Checks: ``min_p_ripe`` (fused ripe probability), ``min_view_p_ripe`` (the least ripe view), ``red_px`` (the masks'
red pixel share), ``surface`` (the coloured surface share), ``shoulders`` (no view saw the shoulders); the surface
rescue (``surface_rescue_share``) is not replayed, so a fruit it vouched for would show its classifier checks.
Prints one line per such fruit, then how many fail each check. Sets as in bench_map_radius_harvest.py. Refuses
held-out plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import collections
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_harvest_losses  # noqa: E402,F401  (sets MUJOCO_GL)
from bench_map_radius_harvest import SETS  # noqa: E402
from seeds import held_out  # noqa: E402

LOST = ("labelled_not_ripe", "below_ripeness_gate")


def failed_checks(gate, fruit) -> list[str]:
    """The gate's checks ``fruit`` (a map fruit) fails, by name."""
    probs = [float(o.label_probs.get("ripe", 0.0)) for o in fruit.observations if o.label_probs]
    out = []
    if float(fruit.label_probs.get("ripe", 0.0)) < gate.min_p_ripe:
        out.append("min_p_ripe")
    if probs and min(probs) < gate.min_view_p_ripe:
        out.append("min_view_p_ripe")
    if fruit.coloured_px_share is not None and fruit.coloured_px_share < gate.min_coloured_px_share:
        out.append("red_px")
    if (gate.min_surface_coloured_share > 0 and fruit.surface_coloured_share is not None
            and fruit.surface_coloured_share < gate.min_surface_coloured_share):
        out.append("surface")
    if gate.wants_shoulders(fruit):
        out.append("shoulders")
    return out


def plant_rows(seed: int, set_name: str, depth: str) -> list[dict]:
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation import trial as trial_mod
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import match_to_gt

    _, _, foliage, _, viewpoints, max_views = SETS[set_name]
    model = default_pick_model()
    rows: list[dict] = []
    orig = trial_mod.TrialScorer.losses

    def losses(self, ended):
        out = orig(self, ended)
        look, _, _, gt = self.last
        fruits = look.semantic_map.fruits()
        m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
        by_gt = {gt[j].id: fruits[i] for i, j, _ in m.pairs}
        truth = {f.id: f for f in self.robot.hw.world.plant.fruits}
        for fid, why in out.items():
            f = by_gt.get(fid)
            if why not in LOST or f is None:
                continue
            rows.append({"plant": seed, "fruit": fid, "why": why, "share": float(truth[fid].coloured_share),
                         "label": f.label, "p_ripe": float(f.label_probs.get("ripe", 0.0)), "views": f.n_views,
                         "surface": f.surface_coloured_share, "shoulders": f.surface_shoulders_seen,
                         "fails": failed_checks(model.gate, f)})
        return out

    trial_mod.TrialScorer.losses = losses
    try:
        cfg = HarvestConfig(depth_mode=depth, foliage=foliage, viewpoints=viewpoints, max_views=max_views)
        trial_mod.run_trial(seed, model, "pipeline", cfg, mode="map", pipeline=sim_pipeline())
    finally:
        trial_mod.TrialScorer.losses = orig
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="dense-tuning", choices=sorted(SETS))
    ap.add_argument("--depth", default="ideal", help="ideal or stereo")
    ap.add_argument("--jobs", type=int, default=2, help="plants run side by side (processes)")
    a = ap.parse_args()
    first, plants = SETS[a.set][:2]
    if held_out(first, plants):
        sys.exit("diag_gate_losses: error: held-out plants are not for diagnosis")
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
        rows = [r for part in pool.map(plant_rows, range(first, first + plants), [a.set] * plants, [a.depth] * plants)
                for r in part]
    fails: collections.Counter = collections.Counter()
    for r in rows:
        surface = "-" if r["surface"] is None else f"{r['surface']:.3f}"
        print(f"plant {r['plant']} fruit {r['fruit']}: {r['why']}, true share {r['share']:.3f}, labelled {r['label']} "
              f"(p ripe {r['p_ripe']:.2f}, {r['views']} views), surface share {surface}, shoulders seen "
              f"{r['shoulders']}: fails {', '.join(r['fails']) or 'none'}")
        fails.update(r["fails"])
    by_why = collections.Counter(r["why"] for r in rows)
    print(f"{a.set}, {a.depth}: " + ", ".join(f"{k} {v}" for k, v in by_why.items()) + "; failing each check: "
          + ", ".join(f"{k} {v}" for k, v in fails.most_common()))
    gate_lost = [r for r in rows if r["why"] == "below_ripeness_gate"]
    print(f"below_ripeness_gate with no view of the shoulders: {sum('shoulders' in r['fails'] for r in gate_lost)} "
          f"of {len(gate_lost)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
