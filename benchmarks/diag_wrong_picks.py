"""What each wrong pick really was, and how far from the line it stood: the harvest loop of `p2ag eval harvest`
on TUNING plants (the shipped pipeline, gate, pick model and confirming look), every attempt scored against the
simulator's truth, then the section "Harvest: how far the wrong picks stood from the class and size cuts
(tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/diag_wrong_picks.py [--sets tuning tuning350 ...] [--depths ideal stereo]
        [--jobs 2] [--force] [--no-results]

For every attempt: the target's true class and coloured share (the class is cut on it: ripe at 0.90, the
Laboro rule), its true radius across (the gripper holds 1.25 cm and over), the map's estimate of both at the
time of the attempt (``Fruit.surface_coloured_share``, ``Fruit.holding_radius_m``) and the confirming look's
close-up radius. A wrong pick (an attempt on a fruit that is not ripe and reachable) is printed with its distance
from the cut it fell on the wrong side of; the table gives, per set, the wrong picks of each kind with the largest
such distance, and the map's error on the true ripe fruit attempted (the precision the cut is read with).

Sets as in bench_map_radius_harvest.py (the same plant seeds, foliage and views). Held-out plants are refused
(benchmarks/seeds.py). Reports: out/bench/wrong_picks_SET_DEPTH.json, reused unless --force.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import SETS  # noqa: E402
from harvest_table import publish  # noqa: E402
from results_md import machine_line  # noqa: E402
from seeds import held_out  # noqa: E402

SECTION = "Harvest: how far the wrong picks stood from the class and size cuts (tuning plants)"
RIPE_SHARE = 0.90  # p2ag.sim.ripening.LABORO_RIPE_SHARE
MIN_RADIUS_M = 0.0125  # the oracle's smallest radius across the gripper holds (p2ag.sim.oracle.ground_truth)


def attempts_of_plant(seed: int, set_name: str, depth: str) -> list[dict]:
    """One row per attempt of the harvest loop on plant ``seed`` (set ``set_name`` of :data:`SETS`)."""
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation.trial import run_trial
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    _, _, foliage, _, viewpoints, max_views = SETS[set_name]
    cfg = HarvestConfig(depth_mode=depth, foliage=foliage, viewpoints=viewpoints, max_views=max_views)
    world = SimWorld(generate_plant(seed, foliage=foliage), scene_seed=seed)
    truth = {f.id: f for f in world.plant.fruits}
    planned: dict[int, dict] = {}
    rows: list[dict] = []

    def on_look(cycle, look, choice) -> None:
        f = next((x for x in look.semantic_map.fruits() if x.id == choice.plan.fruit_id), None) if choice.plan.pick else None
        planned[cycle] = {} if f is None else {"map_share": f.surface_coloured_share, "map_radius_m": f.holding_radius_m,
                                                "label": f.label, "p_ripe": float(f.label_probs.get("ripe", 0.0))}

    def on_cycle(record) -> None:
        if record.report is None or record.outcome is None:
            return
        tgt = record.outcome.get("target_gt")
        f = truth.get(tgt) if tgt is not None else None
        conf = record.confirm or {}
        rows.append({"plant": seed, "cycle": record.cycle, "target": tgt, "cls": None if f is None else f.cls,
                     "share": None if f is None else float(f.coloured_share),
                     "radius_m": None if f is None else float(min(f.radii_m[:2])),
                     "success": bool(record.outcome.get("success")), "close_radius_m": conf.get("radius_m"),
                     **planned.get(record.cycle, {})})

    try:
        trial = run_trial(seed, default_pick_model(), "pipeline", cfg, mode="map", pipeline=sim_pipeline(), world=world,
                          on_cycle=on_cycle, on_look=on_look)
    finally:
        world.close()
    rr = set(trial.ripe_reachable_ids)
    for r in rows:
        r["wrong"] = r["target"] not in rr
        r["kind"] = kind(r) if r["wrong"] else None
    return rows


def kind(row: dict) -> str:
    """What a wrong pick's target was: ``no_fruit``, its class (``half_ripe`` ...), ``too_small`` (ripe, under the
    gripper's smallest radius) or ``out_of_reach`` (ripe and holdable, but the truth's best approach is not clear)."""
    if row["target"] is None:
        return "no_fruit"
    if row["cls"] != "ripe":
        return str(row["cls"])
    return "too_small" if row["radius_m"] < MIN_RADIUS_M else "out_of_reach"


def gap(row: dict) -> float:
    """A wrong pick's distance from the cut it fell on the wrong side of: share points under the ripe cut, mm under
    the gripper's smallest radius, or infinity (no fruit, or out of reach)."""
    if row["kind"] in ("half_ripe", "unripe", "rotten"):
        return 100 * (RIPE_SHARE - row["share"])
    if row["kind"] == "too_small":
        return 1000 * (MIN_RADIUS_M - row["radius_m"])
    return float("inf")


def report_path(set_name: str, depth: str) -> Path:
    return OUT / f"wrong_picks_{set_name}_{depth}.json"


def run(set_name: str, depth: str, jobs: int) -> list[dict]:
    first, plants = SETS[set_name][:2]
    if held_out(first, plants):
        sys.exit("diag_wrong_picks: error: held-out plants are not for diagnosis")
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        parts = pool.map(attempts_of_plant, range(first, first + plants), [set_name] * plants, [depth] * plants)
        rows = [r for part in parts for r in part]
    path = report_path(set_name, depth)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"set": set_name, "depth": depth, "attempts": rows}))
    os.replace(tmp, path)
    return rows


def wrong_line(r: dict) -> str:
    """One wrong pick, with its distance from the cut it fell on the wrong side of."""
    est = (f"map share {r['map_share']:.3f}" if r.get("map_share") is not None else "map share -")
    if r["kind"] in ("half_ripe", "unripe", "rotten"):
        gap = f"true share {r['share']:.3f} ({100 * (RIPE_SHARE - r['share']):.1f} points under the ripe cut), {est}"
    elif r["kind"] == "too_small":
        def cm(key: str) -> str:
            return "-" if r.get(key) is None else f"{100 * r[key]:.2f} cm"
        gap = (f"radius across {100 * r['radius_m']:.2f} cm ({1000 * (MIN_RADIUS_M - r['radius_m']):.1f} mm under "
               f"the gripper's smallest), map {cm('map_radius_m')}, close-up {cm('close_radius_m')}")
    else:
        gap = f"true share {r['share']:.3f}" if r.get("share") is not None else ""
    return f"plant {r['plant']}, cycle {r['cycle']}, {r['kind']}: {gap}"


def summary(set_name: str, depth: str, rows: list[dict]) -> str:
    wrong = [r for r in rows if r["wrong"]]
    cls = [r for r in wrong if r["kind"] in ("half_ripe", "unripe", "rotten")]
    small = [r for r in wrong if r["kind"] == "too_small"]
    other = [r for r in wrong if r["kind"] not in ("half_ripe", "unripe", "rotten", "too_small")]
    ripe = [r for r in rows if not r["wrong"] and r.get("map_share") is not None and r.get("share") is not None]
    err = sorted(abs(r["map_share"] - r["share"]) for r in ripe)
    near = sum(1 for r in rows if not r["wrong"] and r.get("share") is not None and r["share"] < RIPE_SHARE + 0.03)
    farthest_cls = max((RIPE_SHARE - r["share"] for r in cls), default=None)
    farthest_small = max((MIN_RADIUS_M - r["radius_m"] for r in small), default=None)
    return (f"| {set_name} | {depth} | {len(rows)} | {len(wrong)} | {len(cls)}"
            f" | {'-' if farthest_cls is None else f'{100 * farthest_cls:.1f}'} | {len(small)}"
            f" | {'-' if farthest_small is None else f'{1000 * farthest_small:.1f}'} | {len(other)}"
            f" | {near} | {'-' if not err else f'{err[len(err) // 2]:.3f} / {sum(err) / len(err):.3f}'} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", nargs="+", default=["tuning", "tuning350"], choices=sorted(SETS))
    ap.add_argument("--depths", nargs="+", default=["ideal", "stereo"])
    ap.add_argument("--jobs", type=int, default=2, help="plants run side by side (processes)")
    ap.add_argument("--force", action="store_true", help="run again even where a report exists")
    ap.add_argument("--no-results", action="store_true", help="print, do not write docs/RESULTS.md")
    a = ap.parse_args()
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             "`benchmarks/diag_wrong_picks.py`: the harvest loop of `p2ag eval harvest` on TUNING plants (the shipped "
             "pipeline, gate, pick model and confirming look), every attempt scored against the simulator's truth. "
             "*class*: attempts on a fruit of another class than ripe, the class being cut on the true coloured share "
             "(ripe at 0.90); *too small*: on a ripe fruit under the gripper's smallest radius across (1.25 cm); "
             "*farthest*: the largest distance of such a pick from its cut (share points, mm); *ripe near the cut*: "
             "right picks of a ripe fruit under 0.93 coloured; *map share error*: median / mean of |map's surface share "
             "- true share| over the right picks (the precision the cut at 0.88 is read with).", "",
             "| set | depth | attempts | wrong picks | class | farthest (points) | too small | farthest (mm) | other "
             "| ripe near the cut | map share error |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    wrongs: list[str] = []
    gaps: list[float] = []  # every wrong pick's distance from its cut (share points or mm; inf: neither cut)
    for set_name in a.sets:
        for depth in a.depths:
            if depth not in SETS[set_name][3]:
                continue
            path = report_path(set_name, depth)
            rows = json.loads(path.read_text())["attempts"] if path.exists() and not a.force else run(set_name, depth, a.jobs)
            lines.append(summary(set_name, depth, rows))
            wrongs += [f"{set_name}, {depth}: {wrong_line(r)}" for r in rows if r["wrong"]]
            gaps += [gap(r) for r in rows if r["wrong"]]
    notes = ["Every wrong pick: " + "; ".join(wrongs) + "." if wrongs else "No wrong pick."]
    if gaps:
        near = sum(1 for g in gaps if g <= 1.0)
        notes.append(f"{near} of {len(gaps)} wrong picks stood within 1 share point or 1 mm of the cut they fell on the wrong "
                     f"side of; the farthest {max(gaps):.1f}. One fruit's estimate band by band: "
                     "`benchmarks/diag_surface_bands.py PLANT FRUIT [--depth stereo]`.")
    publish(lines, notes, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
