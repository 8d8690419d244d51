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
        "dense-tuning": (2200, 50, "dense", ("ideal",), "nbv", 8)}


def report_path(rule: str, set_name: str, depth: str) -> Path:
    return OUT / f"map_radius_{rule}_{set_name}_{depth}.json"


def write_report(path: Path, set_name: str, depth: str, overrides: dict) -> str:
    """`p2ag eval harvest` on the set ``set_name`` of :data:`SETS` in ``depth`` mode with ``overrides``
    (HarvestConfig fields), its report written to ``path`` whole (a .part file renamed)."""
    from p2ag.evaluation.harvest import evaluate_harvest

    seed, plants, foliage, _, viewpoints, max_views = SETS[set_name]
    rep = evaluate_harvest(plants, seed, depth_mode=depth, baseline=False, foliage=foliage, viewpoints=viewpoints,
                           max_views=max_views, config_overrides=overrides)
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


def harvest(rule: str, set_name: str, depth: str) -> str:
    return write_report(report_path(rule, set_name, depth), set_name, depth, {"map_radius_prior": rule})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rules", nargs="+", default=list(RULES), choices=RULES)
    ap.add_argument("--sets", nargs="+", default=["tuning"], choices=sorted(SETS))
    ap.add_argument("--jobs", type=int, default=2, help="runs side by side (processes)")
    ap.add_argument("--force", action="store_true", help="run again even where a report is kept")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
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
