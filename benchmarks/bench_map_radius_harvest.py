"""The map's rule for a view's radius before its sphere fit (``MapConfig.radius_prior``, set through
``HarvestConfig.map_radius_prior``) in the whole harvest loop of `p2ag eval harvest`, on TUNING plants, then
the section "Harvest: the map's radius rule (tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_map_radius_harvest.py [--rules width fallback outline] [--sets tuning]
        [--jobs 2] [--force] [--no-results]

Rules: ``width`` (shipped: half the mask's width), ``fallback`` (half the width as the fit's prior, the outline
radius where the fit is ill-posed or rejected), ``outline`` (the outline radius for both). Sets: ``tuning``
(plants 200..299, ideal and stereo depth) and ``dense-tuning`` (dense plants 2200..2249, NBV 8, ideal depth).
Reports: out/bench/map_radius_RULE_SET_DEPTH.json, reused unless --force.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from harvest_table import publish, table  # noqa: E402
from results_md import machine_line  # noqa: E402

SECTION = "Harvest: the map's radius rule (tuning plants)"
RULES = ("width", "fallback", "outline")
# name: first seed, plants, foliage, depth modes, viewpoints, max views
SETS = {"tuning": (200, 100, "normal", ("ideal", "stereo"), "quarter-sphere", None),
        "dense-tuning": (2200, 50, "dense", ("ideal",), "nbv", 8),
        # more tuning plants (2026-12-25), first run on the shipped surface checks
        "tuning300": (300, 50, "normal", ("ideal", "stereo"), "quarter-sphere", None),
        # more tuning plants (2026-12-25): the gate's dark-patch check (bench_dark_patches.py) was chosen on their first looks
        "tuning350": (350, 100, "normal", ("ideal", "stereo"), "quarter-sphere", None),
        "dense-tuning2250": (2250, 50, "dense", ("ideal",), "nbv", 8),
        # more tuning plants (2026-12-25): the dark-patch check's cost in the whole loop, after the held-out check
        "tuning450": (450, 100, "normal", ("ideal", "stereo"), "quarter-sphere", None)}


def report_path(rule: str, set_name: str, depth: str) -> Path:
    return OUT / f"map_radius_{rule}_{set_name}_{depth}.json"


def write_report(path: Path, set_name: str, depth: str, overrides: dict, pick_model=None, sets: dict | None = None) -> str:
    """`p2ag eval harvest` on the set ``set_name`` of ``sets`` (default :data:`SETS`; the same tuple per set) in
    ``depth`` mode with ``overrides`` (HarvestConfig fields) and ``pick_model`` (a PickModel; None: the shipped
    default), its report written to ``path`` whole (a .part file renamed)."""
    from p2ag.evaluation.harvest import evaluate_harvest

    seed, plants, foliage, _, viewpoints, max_views = (SETS if sets is None else sets)[set_name]
    rep = evaluate_harvest(plants, seed, depth_mode=depth, baseline=False, foliage=foliage, viewpoints=viewpoints,
                           max_views=max_views, config_overrides=overrides, pick_model=pick_model)
    path.with_suffix(".part").write_text(json.dumps(rep))
    os.replace(path.with_suffix(".part"), path)
    return str(path)


def run_missing(runs: list[tuple], path_of, fn, force: bool, jobs: int) -> None:
    """``fn(*run)`` for each run whose report ``path_of(*run)`` is missing (all with ``force``), ``jobs`` at a time."""
    todo = [x for x in runs if force or not path_of(*x).exists()]
    if todo:
        with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
            for path in pool.map(fn, *zip(*todo)):
                print(f"wrote {path}", flush=True)


def common_args(ap, default_sets: list[str], jobs_help: str = "runs side by side (processes)") -> None:
    """The options every harvest benchmark of these sets shares: --sets, --jobs, --force, --no-results, --note."""
    ap.add_argument("--sets", nargs="+", default=default_sets, choices=sorted(SETS))
    ap.add_argument("--jobs", type=int, default=2, help=jobs_help)
    ap.add_argument("--force", action="store_true", help="run again even where a report is kept")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")


def first_look_pairs(seed: int, config, visit) -> None:
    """Plant ``seed``'s first look (one cycle of the map loop, ``config`` a HarvestConfig, the shipped pipeline and
    pick model): ``visit(scorer, look, choice, fruits, gt, pairs)`` with every map fruit matched to a true fruit
    (``pairs``: (map index, truth index, distance))."""
    from p2ag.decision.pick import default_pick_model
    from p2ag.evaluation import trial as trial_mod
    from p2ag.evaluation.trial import run_trial
    from p2ag.sim.config import sim_pipeline
    from p2ag.sim.oracle import match_to_gt

    orig = trial_mod.TrialScorer.on_choice

    def on_choice(self, cycle, look, choice):
        orig(self, cycle, look, choice)
        if cycle == 0:
            fruits, gt = look.semantic_map.fruits(), self.gt
            m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
            visit(self, look, choice, fruits, gt, m.pairs)

    trial_mod.TrialScorer.on_choice = on_choice
    try:
        run_trial(seed, default_pick_model(), "pipeline", dataclasses.replace(config, max_cycles=1), mode="map",
                  pipeline=sim_pipeline())
    finally:
        trial_mod.TrialScorer.on_choice = orig


def first_look_rows(seed: int, set_name: str, row_of, depth: str = "ideal") -> list[dict]:
    """``row_of(fruit, truth, true_coloured_share, choice)`` (a dict, or None to skip) for every map fruit of plant
    ``seed``'s first look matched to a true fruit, on the set ``set_name`` of :data:`SETS` in ``depth`` mode."""
    from p2ag.sim.config import HarvestConfig

    _, _, foliage, _, viewpoints, max_views = SETS[set_name]
    rows: list[dict] = []

    def visit(scorer, look, choice, fruits, gt, pairs):
        shares = {f.id: float(f.coloured_share) for f in scorer.robot.hw.world.plant.fruits}
        for i, j, _ in pairs:
            r = row_of(fruits[i], gt[j], shares.get(gt[j].id, -1.0), choice)
            if r is not None:
                rows.append({"plant": seed, **r})

    config = HarvestConfig(foliage=foliage, viewpoints=viewpoints, max_views=max_views, depth_mode=depth)
    first_look_pairs(seed, config, visit)
    return rows


def write_first_looks(path: Path, set_name: str, row_of, depth: str = "ideal", jobs: int = 2) -> Path:
    """:func:`first_look_rows` of every plant of the set ``set_name`` (``jobs`` processes; ``row_of`` a module-level
    function), written to ``path`` as one JSON list (through a temporary file: never half written)."""
    seed, plants = SETS[set_name][:2]
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        parts = pool.map(first_look_rows, range(seed, seed + plants), [set_name] * plants, [row_of] * plants,
                         [depth] * plants)
        rows = [r for part in parts for r in part]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rows))
    os.replace(tmp, path)
    return path


def first_look_runs(a, report, row_of, name: str) -> list[tuple[str, str]]:
    """The (set, depth) runs of the parsed options ``a`` (``--sets``, ``--depths``, ``--force``, ``--jobs``), their
    first looks written to ``report(set, depth)`` by :func:`write_first_looks` with ``row_of`` where missing (or with
    ``--force``); exits when a set holds held-out plants (``name``: the script, for the message)."""
    from seeds import held_out

    for s in a.sets:
        if held_out(SETS[s][0], SETS[s][1]):
            sys.exit(f"{name}: error: held-out plants are not for tuning")
    runs = [(s, d) for s in a.sets for d in a.depths if d in SETS[s][3]]
    for s, d in runs:
        if a.force or not report(s, d).exists():
            print(f"wrote {write_first_looks(report(s, d), s, row_of, d, a.jobs)}", flush=True)
    return runs


def harvest(rule: str, set_name: str, depth: str) -> str:
    return write_report(report_path(rule, set_name, depth), set_name, depth, {"map_radius_prior": rule})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rules", nargs="+", default=list(RULES), choices=RULES)
    common_args(ap, ["tuning"])
    a = ap.parse_args()
    from p2ag.sim.config import HarvestConfig

    shipped = HarvestConfig().map_radius_prior
    runs = [(r, s, d) for s in a.sets for d in SETS[s][3] for r in a.rules]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = []
    for r, s, d in runs:
        rows.append((f"{r}{' (shipped)' if r == shipped else ''}", s, json.loads(report_path(r, s, d).read_text())))
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             "`benchmarks/bench_map_radius_harvest.py`: `p2ag eval harvest` with the shipped pipeline, gate and pick model, "
             "the map's radius rule set through `HarvestConfig.map_radius_prior` (`width`: half the mask's width; "
             "`fallback`: the outline radius only where a view's sphere fit is ill-posed or rejected; `outline`: the outline "
             f"radius as the fit's prior too; shipped: `{shipped}`). Tuning plants only. Reports: out/bench/map_radius_RULE_SET_DEPTH.json.", "",
             *table(rows)]
    publish(lines, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
