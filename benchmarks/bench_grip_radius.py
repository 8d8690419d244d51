"""A fruit's radius across (``Fruit.grip_radius_m``: a spheroid fitted to the map fruit's points, stem axis
vertical) against the sphere fit's radius, on TUNING plants: how well each measures what the gripper holds,
then the whole harvest loop with the spheroid fit on and off (``HarvestConfig.map_grip_fit``).

    .venv/bin/python benchmarks/bench_grip_radius.py accuracy [--seed 200 --plants 40] [--no-results]
    .venv/bin/python benchmarks/bench_grip_radius.py harvest [--sets tuning dense-tuning] [--jobs 2] [--force]
        [--no-results] [--note TEXT ...]

*accuracy*: the four quarter-sphere views of each plant (the harvest loop's first look, the shipped pipeline), in
each depth mode; every map fruit matched to a true fruit; its true radius across (the smaller of the two horizontal
semi-axes: ``p2ag.sim.oracle`` counts a fruit graspable from 12.5 mm of it) against the sphere's radius and the
spheroid's (where the map's acceptance rule keeps it, ``p2ag.mapping.semantic_map.grip_radius``; else the sphere's),
computed here for every matched fruit, not only those labelled ripe. Section "Map: a fruit's radius across, from a
spheroid fit". *harvest*: `p2ag eval harvest` on the tuning plants (200..299 both depth modes; dense 2200..2249, NBV
8), the shipped models; reports out/bench/grip_radius_{on,off}_SET_DEPTH.json, reused unless --force; section
"Harvest: the radius across from a spheroid fit (tuning plants)". Tuning plants only: held-out ranges are refused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import SETS, first_look_pairs, run_missing, write_report  # noqa: E402  (the same plant sets)
from harvest_table import publish, table  # noqa: E402
from results_md import machine_line, update_section  # noqa: E402
from seeds import held_out  # noqa: E402

ACCURACY = "Map: a fruit's radius across, from a spheroid fit"
HARVEST = "Harvest: the radius across from a spheroid fit (tuning plants)"
HOLD_MIN_M = 0.0125  # the gripper's smallest radius (p2ag.decision.pick.GRASP_RADIUS_RANGE_M)


def first_look_rows(seed: int, depth: str) -> list[dict]:
    """Every map fruit of plant ``seed``'s first look matched to a true fruit: truth and both radii (m)."""
    from p2ag.mapping.semantic_map import MapConfig, grip_radius
    from p2ag.sim.config import HarvestConfig

    rows: list[dict] = []

    def visit(scorer, look, choice, fruits, gt, pairs):
        plant = {f.id: f for f in scorer.robot.hw.world.plant.fruits}
        for i, j, _ in pairs:
            f, g = fruits[i], gt[j]
            clouds = [o.points_base_m for o in f.observations if o.points_base_m is not None and len(o.points_base_m)]
            t0 = time.process_time()
            grip = grip_radius(clouds, f.center_base_m, f.radius_m, MapConfig())
            cpu_ms = 1e3 * (time.process_time() - t0)
            rows.append({"cpu_ms": cpu_ms, "map_label": f.label, "plant": seed, "fruit": g.id, "cls": g.cls, "ripe_reachable": g.ripe_reachable,
                         "across_m": float(min(plant[g.id].radii_m[:2])), "sphere_m": float(f.radius_m),
                         "grip_m": grip})

    first_look_pairs(seed, HarvestConfig(depth_mode=depth), visit)  # one cycle: the rows are the first look's
    return rows


def accuracy_lines(rows_by_depth: dict[str, list[dict]], seed: int, plants: int) -> list[str]:
    def q(e, p):
        return f"{1e3 * float(np.quantile(e, p)):+.2f}"

    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             f"`benchmarks/bench_grip_radius.py accuracy --seed {seed} --plants {plants}`: tuning plants {seed}..{seed + plants - 1}, "
             "the harvest loop's first look (the four quarter-sphere views, the shipped pipeline), each map fruit matched to "
             "a true fruit. *Across*: the true fruit's radius across (the smaller horizontal semi-axis; the simulator's fruit "
             "are flattened: height 0.86-0.96 of it for cherry fruit, 0.78-0.90 for the others), which the oracle holds "
             "graspable from 12.5 mm. *Sphere*: the map's fitted radius (`radius_m`); *spheroid*: `grip_radius` (the "
             "spheroid's radius across where the map's rule keeps it, else the sphere's). Errors in mm (estimate - across); "
             "*small*: across under 20 mm. The last columns count the fruit of 12.5-15 mm across (holdable, at the "
             "gripper's limit) an estimate puts at 12.5 mm or more (+ 0 and + 0.5 mm), and the fruit under 12.5 mm it puts "
             "there (too small, a wrong pick if ripe and attempted).", "",
             "| depth | radius | map fruit | spheroid kept | error median | small: median | small: q05 | small: q10 | small: q90 | small: q95 "
             "| holdable 12.5-15 mm at >= 12.5 | at >= 13.0 | too small at >= 12.5 | at >= 13.0 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    cpu: dict[str, tuple[list[float], list[float]]] = {}
    for depth, rows in rows_by_depth.items():
        across = np.array([r["across_m"] for r in rows])
        sphere = np.array([r["sphere_m"] for r in rows])
        grip = np.array([r["sphere_m"] if r["grip_m"] is None else r["grip_m"] for r in rows])
        kept = np.mean([r["grip_m"] is not None for r in rows])
        small = across < 0.02
        edge = (across >= HOLD_MIN_M) & (across < 0.015)
        tiny = across < HOLD_MIN_M
        cpu[depth] = ([r["cpu_ms"] for r in rows],
                      [sum(r["cpu_ms"] for r in rows if r["plant"] == p and r["map_label"] == "ripe") for p in sorted({r["plant"] for r in rows})])
        for name, est in (("sphere (`radius_m`)", sphere), ("spheroid (`grip_radius_m`)", grip)):
            e = est - across
            lines.append(f"| {depth} | {name} | {len(rows)} | {kept:.2f} | {1e3 * np.median(e):+.2f} | {1e3 * np.median(e[small]):+.2f} "
                         f"| {q(e[small], 0.05)} | {q(e[small], 0.1)} | {q(e[small], 0.9)} | {q(e[small], 0.95)} "
                         f"| {int(np.sum(edge & (est >= HOLD_MIN_M)))} of {int(edge.sum())} | {int(np.sum(edge & (est >= HOLD_MIN_M + 0.0005)))} "
                         f"| {int(np.sum(tiny & (est >= HOLD_MIN_M)))} of {int(tiny.sum())} | {int(np.sum(tiny & (est >= HOLD_MIN_M + 0.0005)))} |")
    lines += ["", "CPU time of the spheroid fit (this process, one thread): " + "; ".join(
        f"{d}: {np.median(per):.1f} ms per fruit (median), {np.median(look):.1f} ms per first look for its matched fruit the map "
        f"labelled ripe (median; maximum {np.max(look):.1f})" for d, (per, look) in cpu.items()) + "."]
    return lines


def report_path(grip: str, set_name: str, depth: str) -> Path:
    return OUT / f"grip_radius_{grip}_{set_name}_{depth}.json"


def harvest(grip: str, set_name: str, depth: str) -> str:
    return write_report(report_path(grip, set_name, depth), set_name, depth, {"map_grip_fit": grip == "on"})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    acc = sub.add_parser("accuracy", help="first looks: the radius across, sphere against spheroid")
    acc.add_argument("--seed", type=int, default=200)
    acc.add_argument("--plants", type=int, default=40)
    acc.add_argument("--depths", nargs="+", default=["ideal", "stereo"])
    acc.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    har = sub.add_parser("harvest", help="the harvest loop with the spheroid fit on and off")
    har.add_argument("--sets", nargs="+", default=["tuning"], choices=sorted(SETS))
    har.add_argument("--grip", nargs="+", default=["off", "on"], choices=("off", "on"))
    har.add_argument("--jobs", type=int, default=2, help="runs side by side (processes)")
    har.add_argument("--force", action="store_true", help="run again even where a report is kept")
    har.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    har.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    a = ap.parse_args()
    if a.what == "accuracy":
        seeds = range(a.seed, a.seed + a.plants)
        if any(held_out(s) for s in seeds):
            raise SystemExit("bench_grip_radius: held-out plants (benchmarks/seeds.py) are not for tuning")
        from rich.progress import track

        rows = {d: [r for s in track(seeds, description=f"first looks ({d})") for r in first_look_rows(s, d)] for d in a.depths}
        (OUT / f"grip_radius_accuracy_{a.seed}_{a.plants}p.json").write_text(json.dumps(rows))
        lines = accuracy_lines(rows, a.seed, a.plants)
        print("\n".join(lines))
        if not a.no_results:
            update_section(ACCURACY, "\n".join(lines))
        return 0
    from p2ag.sim.config import HarvestConfig

    shipped = "on" if HarvestConfig().map_grip_fit else "off"
    runs = [(g, s, d) for s in a.sets for d in SETS[s][3] for g in a.grip]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = [(f"spheroid fit {g}{' (shipped)' if g == shipped else ''}", s, json.loads(report_path(g, s, d).read_text()))
            for g, s, d in runs]
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             "`benchmarks/bench_grip_radius.py harvest`: `p2ag eval harvest --no-baseline` with the shipped pipeline, gate "
             "and pick model; *on*: the map measures a ripe fruit's radius across by the spheroid fit (`Fruit.grip_radius_m`), "
             "which the gate's radius check and the pick model's `margin_m` then use; *off*: the sphere's radius, as before "
             "(`HarvestConfig.map_grip_fit`). Tuning plants only. Reports: out/bench/grip_radius_{on,off}_SET_DEPTH.json.", "",
             *table(rows)]
    publish(lines, a.note, HARVEST, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
