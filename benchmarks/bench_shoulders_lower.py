"""Ripe fruit whose shoulders no view saw: the surface share's lower bound (``Fruit.surface_lower_share``) on TUNING
plants' first looks and the gate's rule on it (``PickGate.shoulders_lower_share``) in the whole loop, then the section
"Harvest: ripe fruit whose shoulders no view saw, the surface share's lower bound" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_shoulders_lower.py [--sets tuning tuning350 dense-tuning] [--depths ideal stereo]
        [--jobs 2] [--force] [--no-results]

First looks (the shipped pipeline, gate and pick model; out/bench/shoulders_lower_SET_DEPTH.json): every map fruit
labelled ripe that no view saw the shoulders of (``Fruit.surface_shoulders_seen`` false), with its true class and
coloured share and the lower bound of its surface share (the bands above the highest seen one taken green,
:mod:`p2ag.mapping.surface_colour`). The loop: the reports of ``benchmarks/bench_shoulders.py`` for the variants
*shipped* (the rule off, as shipped; *shipped-nodark* where no *shipped* report was made) and *shipped-lower090* (on
at 0.90), where the latter exists. Sets as in bench_map_radius_harvest.py.
Refuses held-out plants.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import SETS, common_args, first_look_runs  # noqa: E402
from bench_shoulders import label, report_path as loop_report  # noqa: E402
from harvest_table import publish, table  # noqa: E402
from results_md import machine_line  # noqa: E402

SECTION = "Harvest: ripe fruit whose shoulders no view saw, the surface share's lower bound"
#: the loop's baseline per set: the shipped settings, else those before the rescue's rot guard (the same but for it)
BASELINES = ("shipped", "shipped-nodark")


def _row(f, g, share: float, choice) -> dict | None:
    if f.label != "ripe" or f.surface_shoulders_seen is not False:
        return None
    return {"fruit": g.id, "cls": g.cls, "ripe_reachable": g.ripe_reachable, "share": round(share, 4),
            "surface": f.surface_coloured_share, "lower": f.surface_lower_share,
            "p_ripe": round(float(f.label_probs.get("ripe", 0.0)), 3), "views": len(f.observations)}


def report(set_name: str, depth: str) -> Path:
    return OUT / f"shoulders_lower_{set_name}_{depth}.json"


def first_look_lines(runs: list[tuple[str, str]]) -> list[str]:
    out = ["| set | depth | labelled ripe, shoulders unseen | of them ripe reachable | lower bound >= 0.90 (ripe reachable) "
           "| not ripe: true share, lower bound | largest lower bound of a fruit not ripe |", "|---|---|---|---|---|---|---|"]
    for s, d in runs:
        rows = [r for r in json.loads(report(s, d).read_text()) if r["lower"] is not None]
        ripe = [r for r in rows if r["ripe_reachable"]]
        other = sorted((r for r in rows if r["cls"] != "ripe"), key=lambda r: -r["lower"])
        listed = ", ".join(f"{r['cls']} {r['share']:.3f} / {r['lower']:.3f}" for r in other) or "-"
        top = f"{other[0]['lower']:.3f}" if other else "-"
        out.append(f"| {s} | {d} | {len(rows)} | {len(ripe)} | {sum(r['lower'] >= 0.9 - 1e-9 for r in ripe)} | {listed} | {top} |")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common_args(ap, ["tuning", "tuning350", "dense-tuning"], "processes side by side")
    ap.add_argument("--depths", nargs="+", default=["ideal", "stereo"], choices=["ideal", "stereo"])
    a = ap.parse_args()
    runs = first_look_runs(a, report, _row, "bench_shoulders_lower")
    loops = [(label(v), s, json.loads(loop_report(v, s, d).read_text()))
             for s in SETS for d in ("ideal", "stereo") if loop_report("shipped-lower090", s, d).exists()
             for v in (next((b for b in BASELINES if loop_report(b, s, d).exists()), None), "shipped-lower090") if v]
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the tables were written.", "",
             "`benchmarks/bench_shoulders_lower.py`. A fruit labelled ripe must have had its shoulders seen "
             "(`PickGate.require_shoulders_seen`: seen from the side or below, a half-ripe fruit with green shoulders looks "
             "ripe). But the class is cut on the coloured share (ripe at 0.90), and the shoulders are the top band of ten of "
             "equal area: a fruit seen red up to the band under them would be at least 0.90 coloured whatever they show, if "
             "the map read those bands right. The map's "
             "lower bound of the share (`Fruit.surface_lower_share`, `surface_lower_share` in map.json) takes every band "
             "above the highest seen one green, and an unseen band below it as red as the nearest seen one above (colour "
             "spreads from the blossom end); the gate lets a fruit whose shoulders no view saw pass the rule when the bound "
             "is at least `PickGate.shoulders_lower_share` (measured at 0.90; off in the shipped gate). First looks of TUNING plants (the shipped pipeline and "
             "gate): map fruit labelled ripe that no view saw the shoulders of, their true class and share, the bound.", "",
             *first_look_lines(runs), "",
             "The whole loop (`benchmarks/bench_shoulders.py --variants shipped shipped-lower090`, `p2ag eval harvest "
             "--no-baseline`, the shipped pipeline, gate and pick model but for the rule):", "", *table(loops)]
    notes = ["*shipped*: the shipped settings, the rule off (`shoulders_lower_share` over 1); *shipped-nodark* where no "
             "*shipped* report was made: the same without the rescue's rot guard (`surface_rescue_max_p_rotten`); "
             "*shipped-lower090*: the rule at 0.90. Tuning plants only.", *a.note]
    publish(lines, notes, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
