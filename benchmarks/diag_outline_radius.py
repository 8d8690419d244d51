"""How well one view's mask measures its fruit's radius, against the renderer's silhouettes (TUNING plants).

    .venv/bin/python benchmarks/diag_outline_radius.py --seeds 2221 2224 2235 2244 --foliage dense --viewpoints nbv --max-views 8
    .venv/bin/python benchmarks/diag_outline_radius.py --seeds 203 205 209 --foliage normal --viewpoints quarter-sphere --max-views 4

Runs the map loop of ``p2ag eval harvest`` (the shipped pipeline) up to the first decision of each plant and
takes every mask of that look (its source's views and targeted looks) that lies mostly on one true fruit.
For each: the fruit's silhouette radius in pixels (the projected sphere of ``p2ag.sim.oracle.gt_radius``)
and its visible share (the renderer's pixels of that fruit over that disc: oracle, for the diagnosis only),
then the estimates in pixels: half the mask's width on the centroid row (the paper's), the radius of the
equal-area disc, the smallest enclosing circle (``p2ag.geometry.silhouette.enclosing_circle``), and the map's
outline rule (``p2ag.mapping.semantic_map.outline_radius`` in pixels: half the width when at least
``complete_edge_share`` of the outline is free, else max(half width, ``enclosing_radius_share`` x enclosing)).
Prints a markdown table: median relative error and median absolute relative error per visible-share bin.
Tuning plants only: the script refuses the held-out plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from seeds import held_out

os.environ.setdefault("MUJOCO_GL", "egl")

ESTIMATES = ("half width", "equal-area disc", "enclosing circle", "outline rule (map)")


def first_look_masks(seed: int, foliage: str, viewpoints: str, max_views: int, depth: str) -> list[tuple[float, float, list[float]]]:
    """``(visible share, true radius px, [estimates px])`` for every mask on a true fruit in the plant's first look."""
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation import trial as trial_mod
    from p2ag.evaluation.trial import run_trial
    from p2ag.geometry.measure import row_extent
    from p2ag.geometry.moments import mask_moments
    from p2ag.geometry.silhouette import enclosing_circle, free_edge_share
    from p2ag.mapping.semantic_map import MapConfig
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import gt_radius

    cfg = MapConfig()
    rows: list[tuple[float, float, list[float]]] = []
    orig = trial_mod.TrialScorer.on_choice

    class Done(Exception):
        pass

    def on_choice(self, cycle, look, choice):
        orig(self, cycle, look, choice)
        plant = self.robot.world.plant
        caps = list(look.captures) + [i.capture for i in look.inspections if i.capture is not None]
        for c in caps:
            ids = self.robot.render_of(c.frame).instance_ids
            T, cam = c.frame.T_base_cam, c.frame.camera
            for m in c.instances.masks:
                if m.sum() < 30:
                    continue
                cnt = np.bincount(ids[m].astype(np.int64))
                gid = int(np.argmax(cnt))
                if gid == 0 or cnt[gid] < 0.5 * m.sum() or gid in self.robot.removed:
                    continue
                R = gt_radius(plant.fruit(gid).radii_m)
                p = T[:3, :3].T @ (self.robot.hw.fruit_center(gid) - T[:3, 3])
                d = float(np.linalg.norm(p))
                true_px = cam.fx * R / math.sqrt(d * d - R * R) * (d / p[2])
                vis = min(1.0, float(np.count_nonzero(ids == gid)) / (math.pi * true_px ** 2))
                area, cu, cv = mask_moments(m)
                _, c0, c1 = row_extent(m, cu, cv)
                half = 0.5 * (c1 - c0 + 1)
                enc = enclosing_circle(m)[1]
                free = free_edge_share(m, c.frame.depth_m)
                rule = half if free >= cfg.complete_edge_share else max(half, cfg.enclosing_radius_share * enc)
                rows.append((vis, true_px, [half, math.sqrt(area / math.pi), enc, rule]))
        raise Done

    trial_mod.TrialScorer.on_choice = on_choice
    try:
        run_trial(seed, default_pick_model(), "pipeline", HarvestConfig(foliage=foliage, viewpoints=viewpoints,
                                                                        max_views=max_views, depth_mode=depth),
                  mode="map", pipeline=sim_pipeline())
    except Done:
        pass
    finally:
        trial_mod.TrialScorer.on_choice = orig
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", type=int, required=True)
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--viewpoints", default="nbv")
    ap.add_argument("--max-views", type=int, default=8)
    ap.add_argument("--depth", default="ideal")
    args = ap.parse_args()
    if any(held_out(s) for s in args.seeds):
        raise SystemExit("diag_outline_radius: held-out plants (benchmarks/seeds.py) are not for diagnosis")
    rows = [r for s in args.seeds for r in first_look_masks(s, args.foliage, args.viewpoints, args.max_views, args.depth)]
    print(f"plants {' '.join(map(str, args.seeds))}, {args.foliage} foliage, {args.viewpoints} (up to {args.max_views} views), "
          f"{args.depth} depth: {len(rows)} masks")
    print("")
    print("| visible share | masks | " + " | ".join(f"{e}: median (median abs) rel. error" for e in ESTIMATES) + " |")
    print("|---|---|" + "---|" * len(ESTIMATES))
    for lo, hi in ((0.0, 0.5), (0.5, 0.8), (0.8, 1.01)):
        sel = [(t, est) for v, t, est in rows if lo <= v < hi]
        if not sel:
            continue
        cells = []
        for k in range(len(ESTIMATES)):
            e = np.array([(est[k] - t) / t for t, est in sel])
            cells.append(f"{100 * np.median(e):+.0f} % ({100 * np.median(np.abs(e)):.0f} %)")
        print(f"| {lo:.1f}-{min(hi, 1.0):.1f} | {len(sel)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
