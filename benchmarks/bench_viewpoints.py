"""Crowded plants and where to look from: per-fruit visibility of each foliage level from the
paper's four views, and fixed vs random vs planned viewpoints at equal numbers of views, then the
sections "Viewpoints: per-fruit visibility" and "Viewpoints: fixed, random and planned views" of
docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_viewpoints.py [--seed 6000] [--plants 20] [--foliage normal dense]
        [--sources quarter-sphere sphere8 random8 nbv] [--visibility-plants 20] [--from-json]

Seeds: the foliage levels were tuned on plants 2200..2205, the planner (threshold, weights, candidate
poses) on dense tuning plants 2220, 2244, 2221, checked on 2224, 2240, 2235, 2249, 2248 (benchmarks/diag_nbv_tune.py); the figures in docs/RESULTS.md are on held-out plants 6000..
(used for nothing else). Every cell is ``p2ag eval harvest --foliage F --viewpoints V --max-views 8``
with the shipped pipeline (YOLACT + the classifier calibrated for the simulated camera), ideal depth,
no baseline, and the loop's targeted looks unless ``--no-targeted-looks`` (the harvest comparison with and
without them: benchmarks/bench_targeted_looks.py). Reports go to out/bench/viewpoints_*.json; a cell whose report exists is not rerun.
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

VIEWS_LABEL = {"quarter-sphere": "fixed 4 (quarter sphere)", "sphere8": "fixed 8 (sphere8)", "random8": "random 8 (4 + 4 random)",
               "nbv": "NBV, budget 8 (4 + planned)"}


def pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def quarter_visibility(seeds: range, foliage: str) -> dict:
    """Per-fruit visibility of the ripe reachable fruit from the four quarter-sphere views (no perception, no harvest)."""
    from types import SimpleNamespace

    from p2ag.decision.grasp import GraspPlanner
    from p2ag.evaluation.visibility import look_visibility, visibility_summary
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.oracle import ground_truth
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.config import HarvestConfig
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld

    fruit = []
    for s in seeds:
        with SimWorld(generate_plant(s, foliage=foliage), scene_seed=s) as world:
            cfg = HarvestConfig()
            robot = SimRobot(world, cfg, seed=s)
            vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
            gt = ground_truth(robot, GraspPlanner(robot.grasp_config), {v.name: v.eye_base_m for v in vps})
            caps = []
            for v in vps:
                robot.move_camera(v.T_base_cam)
                caps.append(SimpleNamespace(frame=robot.capture()))
            fruit += [(f.views_seen, f.mean_fraction) for f in look_visibility(robot, caps, [g.id for g in gt if g.ripe_reachable])]
    return {"foliage": foliage, "seeds": [seeds.start, seeds.stop - 1], **visibility_summary(fruit)}


def visibility_row(label: str, v: dict) -> str:
    h = v["views_histogram"]
    le1 = None if h["0"] is None else h["0"] + h["1"]
    return (f"| {label} | {v['seeds']} | {v['n']} | {pct(h['0'])} | {pct(h['1'])} | {pct(h['2'])} | {pct(h['3+'])} | {pct(le1)} | "
            f"{v['mean_visible_fraction']:.2f} |")


def cell_row(rep: dict) -> str:
    h, m, d, views = rep["harvest"], rep["map"], rep["detection"], rep["views"]
    per_view = views.get("planning_s_per_planned_view_median")
    per_view_cpu = views.get("planning_cpu_s_per_planned_view_median")
    plan = "-" if per_view is None else f"{1000 * per_view:.0f} ({1000 * per_view_cpu:.0f} CPU)"
    all_cpu = views.get("all_looks_planning_cpu_s_per_planned_view")
    if all_cpu is not None:
        plan += f"; all looks {1000 * views['all_looks_planning_s_per_planned_view']:.0f} ({1000 * all_cpu:.0f} CPU)"
    cyc = rep["cycle_s"]["total_median"]
    return (f"| {rep['foliage']} | {VIEWS_LABEL.get(rep['viewpoints'], rep['viewpoints'])} | {views['per_look_mean']} | "
            f"{pct(d['rate'])} ({d['ripe_reachable_detected']} / {d['ripe_reachable']}) | {pct(m['recall'])} | {pct(m['precision'])} | "
            f"{pct(h['success_rate'])} ({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['wrong_picks']} | "
            f"{cyc:.1f} | {plan} |")


def targets(reports: list[dict]) -> list[str]:
    """The issue's targets, judged on the reports at hand (dense and normal plants)."""
    by = {(r["foliage"], r["viewpoints"]): r for r in reports}
    out = ["Targets of issue 22, on these plants:"]
    dn, dq = by.get(("dense", "nbv")), by.get(("dense", "quarter-sphere"))
    if dn and dq:
        a, b = dn["detection"]["rate"], dq["detection"]["rate"]
        out.append(f"- dense: NBV detects {pct(a)} of the ripe reachable fruit within 8 views (target >= 95 %: "
                   f"{'met' if a >= 0.95 else 'missed'}), the four fixed views {pct(b)} (target <= 80 %: {'met' if b <= 0.8 else 'missed'}).")
        h = dn["harvest"]
        ok = (h["success_rate"] or 0) >= 0.9 and h["wrong_picks"] == 0
        out.append(f"- dense: harvest success with NBV {pct(h['success_rate'])}, {h['wrong_picks']} wrong picks "
                   f"(target >= 90 % and 0: {'met' if ok else 'missed'}).")
        cpu = dn["views"].get("all_looks_planning_cpu_s_per_planned_view")
        wall = dn["views"].get("all_looks_planning_s_per_planned_view")
        if cpu is not None:
            out.append(f"- NBV planning per planned view: {1000 * cpu:.0f} ms CPU, {1000 * wall:.0f} ms wall on the loaded machine "
                       f"(target <= 50 ms: {'met' if cpu <= 0.05 else 'missed'} in CPU time).")
    nn, nq = by.get(("normal", "nbv")), by.get(("normal", "quarter-sphere"))
    if nn and nq:
        worse = []
        for name, a, b, higher in (("detected", nn["detection"]["rate"], nq["detection"]["rate"], True),
                                   ("map recall", nn["map"]["recall"], nq["map"]["recall"], True),
                                   ("map precision", nn["map"]["precision"], nq["map"]["precision"], True),
                                   ("harvest", nn["harvest"]["success_rate"], nq["harvest"]["success_rate"], True),
                                   ("wrong picks", nn["harvest"]["wrong_picks"], nq["harvest"]["wrong_picks"], False),
                                   ("cycle s", nn["cycle_s"]["total_median"], nq["cycle_s"]["total_median"], False)):
            if a is not None and b is not None and ((a < b) if higher else (a > b)):
                worse.append(name)
        out.append(f"- normal: NBV no worse than the four fixed views except in views used: "
                   f"{'met' if not worse else 'missed (worse in ' + ', '.join(worse) + ')'}.")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=6000)
    ap.add_argument("--plants", type=int, default=20)
    ap.add_argument("--foliage", nargs="+", default=["normal", "dense"])
    ap.add_argument("--sources", nargs="+", default=["quarter-sphere", "sphere8", "random8", "nbv"])
    ap.add_argument("--visibility-plants", type=int, default=20, help="plants per foliage level for the visibility table")
    ap.add_argument("--visibility-seed", type=int, default=None, help="first plant of the visibility table (default --seed)")
    ap.add_argument("--no-harvest", action="store_true", help="only the visibility table")
    ap.add_argument("--no-visibility", action="store_true", help="only the harvest cells")
    ap.add_argument("--only-sparse-visibility", action="store_true",
                    help="compute the visibility table's own runs for sparse only (normal and dense come from their quarter-sphere cells)")
    ap.add_argument("--from-json", action="store_true", help="only rebuild the sections from out/bench/viewpoints_*.json")
    ap.add_argument("--targeted-looks", action=argparse.BooleanOptionalAction, default=True,
                    help="the harvest loop's targeted looks (p2ag.harvest.inspect; the table of 2026-12-21 was made before them: "
                         "--no-targeted-looks reproduces it); reports without them end in _notargeted.json")
    ap.add_argument("--section-suffix", default="", help="appended to both section names (a run on other plants gets sections "
                    "of its own instead of replacing the earlier ones), e.g. ', 20 held-out plants 3450..3469'")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    from p2ag.commands.evaluate import run_eval_harvest

    vseed = args.seed if args.visibility_seed is None else args.visibility_seed
    levels = ["sparse"] if args.only_sparse_visibility else ["sparse", "normal", "dense"]
    for level in levels:
        path = OUT / f"viewpoints_visibility_{level}_{vseed}_{args.visibility_plants}.json"
        if not path.exists() and not args.from_json and not args.no_visibility:
            t = time.perf_counter()
            path.write_text(json.dumps(quarter_visibility(range(vseed, vseed + args.visibility_plants), level), indent=1))
            print(f"visibility {level}: {time.perf_counter() - t:.0f} s", flush=True)
    reports = []
    for foliage in args.foliage:
        for source in args.sources:
            path = OUT / f"viewpoints_{foliage}_{source}_{args.seed}_{args.plants}{'' if args.targeted_looks else '_notargeted'}.json"
            if not path.exists() and not args.from_json and not args.no_harvest:
                t = time.perf_counter()
                print(f"eval harvest: {foliage}, {source}, seeds {args.seed}..{args.seed + args.plants - 1}", flush=True)
                run_eval_harvest(path, args.plants, args.seed, "ideal", "pipeline", "default", baseline=False, foliage=foliage,
                                 viewpoints=source, max_views=8, targeted_looks=args.targeted_looks)
                print(f"  {time.perf_counter() - t:.0f} s", flush=True)
            if path.exists():
                reports.append(json.loads(path.read_text()))
    # the visibility table: a level's own visibility file, else the first look of its quarter-sphere harvest cell
    vis = []
    for level in ("sparse", "normal", "dense"):
        path = OUT / f"viewpoints_visibility_{level}_{vseed}_{args.visibility_plants}.json"
        cell = next((r for r in reports if r["foliage"] == level and r["viewpoints"] == "quarter-sphere"), None)
        if path.exists():
            v = json.loads(path.read_text())
            vis.append((level, {**v, "seeds": f"{v['seeds'][0]}..{v['seeds'][1]}"}))
        elif cell is not None:
            vis.append((level, {**cell["visibility"], "seeds": f"{cell['seed']}..{cell['seed'] + cell['plants'] - 1}"}))
    if vis and not args.no_visibility:
        body = [machine_line() + " 2 CPU cores, shared with other jobs.", "",
                "`benchmarks/bench_viewpoints.py`: the ripe reachable fruit of held-out plants (column plants; "
                "`--foliage` levels tuned on plants 2200..2205) and how many of the paper's four quarter-sphere views see each one "
                "(at least 40 pixels of its id in the renderer's instance mask); the visible fraction is its visible pixels over "
                "its unoccluded silhouette, averaged over the four views. Pictures: docs/SIMULATOR.md.", "",
                "| foliage | plants | ripe reachable fruit | seen in 0 views | 1 | 2 | 3+ | at most 1 | mean visible fraction |",
                "|---|---|---|---|---|---|---|---|---|", *[visibility_row(level, v) for level, v in vis]]
        update_section("Viewpoints: per-fruit visibility" + args.section_suffix, "\n".join(body))
    if reports:
        n = reports[0]["plants"]
        load = os.getloadavg()
        body = [machine_line() + f" 2 CPU cores, shared with other jobs (load average {load[0]:.0f} (1 min), {load[2]:.0f} (15 min) "
                "when the table was written: wall times are inflated; the planning column gives CPU time of the planning thread beside "
                "the wall time).", "",
                f"`benchmarks/bench_viewpoints.py`: `p2ag eval harvest --plants {n} --seed {args.seed} --foliage F --viewpoints V "
                f"--max-views 8 --no-baseline` (held-out plants {args.seed}..{args.seed + n - 1}; the foliage was tuned on plants "
                "2200..2205, the planner on dense plants 2220, 2244, 2221, checked on 2224, 2240, 2235, 2249, 2248 (section \"Viewpoints: why the "
                "planner missed the hidden fruit\")), the shipped pipeline, ideal depth. Views: the mean number of views of the first look. Detected: ripe "
                "reachable fruit in at least one view's segmentation (first look). Map recall / precision: the first look's map "
                "against the truth. Harvest: ripe reachable fruit picked. Cycle: median seconds per cycle (moving, rendering, "
                "perception, planning, picking). Planning: milliseconds of view planning per planned view, wall (CPU of the planning thread; the process's would add the segmenter's spinning worker threads): "
                "the median over the plants' first looks, then over every look of every plant (the IK reach answers are kept "
                "from one look to the next); it includes the occupancy-grid integration, the gain of every candidate and the IK "
                "reach checks.", "",
                "| foliage | views | views per look | detected | map recall | map precision | harvest | wrong picks | cycle s | planning ms / view |",
                "|---|---|---|---|---|---|---|---|---|---|", *[cell_row(r) for r in reports]]
        if n < 20:
            body += ["", f"{n} plants per cell, not 20: a cell of 20 plants takes most of an hour on the shared 2 cores."]
        have = {(r["foliage"], r["viewpoints"]) for r in reports}
        missing = [f"{f} / {v}" for f in args.foliage for v in args.sources if (f, v) not in have]
        if missing:
            body += ["", f"Cells not measured yet (no report in out/bench): {', '.join(missing)}."]
        body += ["", *targets(reports)]
        update_section("Viewpoints: fixed, random and planned views" + args.section_suffix, "\n".join(body))
    return 0


if __name__ == "__main__":
    sys.exit(main())
