"""The map's coloured surface share (``Fruit.surface_coloured_share``) against the truth on TUNING plants' first
looks, then the section "Map: the coloured share of a fruit's surface from its views (first looks, tuning plants)"
of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_surface_colour.py [--sets tuning dense-tuning] [--depths ideal stereo] [--jobs 2]

The first look of every plant (the shipped pipeline, gate and pick model), every map fruit labelled ripe or
half-ripe matched to its true fruit: the map's surface share (its views' red pixels laid onto its sphere, in bands
about the vertical, :mod:`p2ag.mapping.surface_colour`), the bands seen, and the red pixel share of its masks
beside the fruit's true coloured share and class; out/bench/surface_colour_SET_DEPTH.json. The tables: how far
the estimate is from the truth, and for a cut c on it, how many ripe reachable fruit labelled ripe fall under c
against how many half-ripe fruit labelled ripe that the shipped gate passes stay over it. Sets as in
bench_map_radius_harvest.py. Refuses held-out plants.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import SETS, common_args, first_look_runs  # noqa: E402
from harvest_table import publish  # noqa: E402
from results_md import machine_line  # noqa: E402

SECTION = "Map: the coloured share of a fruit's surface from its views (first looks, tuning plants)"
CUTS = (0.80, 0.83, 0.85, 0.87, 0.88, 0.89, 0.90)


def _row(f, g, share: float, choice) -> dict | None:
    if f.label not in ("ripe", "half_ripe"):
        return None
    return {"fruit": g.id, "cls": g.cls, "ripe_reachable": g.ripe_reachable, "label": f.label, "share": round(share, 4),
            "p_ripe": round(float(f.label_probs.get("ripe", 0.0)), 3),
            "gate": None if choice.decision is None else choice.decision.gated.get(f.id), "px_share": f.coloured_px_share,
            "surface": f.surface_coloured_share, "observed": f.surface_observed_share, "shoulders": f.surface_shoulders_seen,
            "views": len(f.observations)}


def report(set_name: str, depth: str) -> Path:
    return OUT / f"surface_colour_{set_name}_{depth}.json"


def lines_for(set_name: str, depth: str) -> list[str]:
    rows = [r for r in json.loads(report(set_name, depth).read_text()) if r["surface"] is not None]
    seed, plants = SETS[set_name][:2]
    err = np.array([r["surface"] - r["share"] for r in rows if r["share"] >= 0])
    px_err = np.array([r["px_share"] - r["share"] for r in rows if r["share"] >= 0 and r["px_share"] is not None])
    ripe = [r for r in rows if r["label"] == "ripe" and r["ripe_reachable"]]
    half = [r for r in rows if r["label"] == "ripe" and r["cls"] == "half_ripe"]
    passed = [r for r in half if not r["gate"]]
    out = [f"*{set_name}* ({seed}..{seed + plants - 1}, {depth} depth, first looks): {len(rows)} map fruit labelled ripe or "
           f"half-ripe with a surface share; estimate minus true coloured share: median {np.median(err):+.3f}, "
           f"mean absolute {np.mean(np.abs(err)):.3f}, 90 % of |error| under {np.quantile(np.abs(err), 0.9):.3f} "
           f"(the masks' red pixel share: median {np.median(px_err):+.3f}, mean absolute {np.mean(np.abs(px_err)):.3f}). "
           f"Labelled ripe: {len(ripe)} ripe reachable fruit, {len(half)} half-ripe fruit ({len(passed)} of them passed by the "
           "shipped gate).", "",
           "| cut on the surface share | ripe reachable labelled ripe under it | half-ripe labelled ripe over it | of those, passed by the shipped gate |",
           "|---|---|---|---|"]
    for c in CUTS:
        out.append(f"| {c:.2f} | {sum(r['surface'] < c for r in ripe)} of {len(ripe)} | {sum(r['surface'] >= c for r in half)} "
                   f"of {len(half)} | {sum(r['surface'] >= c for r in passed)} of {len(passed)} |")
    out += ["", "Half-ripe fruit labelled ripe, and the ripe reachable ones labelled ripe of lowest surface share (true "
            "coloured share, the estimate, bands seen, the masks' red pixel share, views, the shipped gate's verdict):", "",
            "| plant | fruit | class | true share | surface share | bands seen | red pixel share | views | gate |",
            "|---|---|---|---|---|---|---|---|---|"]
    low = sorted(ripe, key=lambda r: r["surface"])[:5]
    for r in sorted(half, key=lambda r: -r["surface"]) + low:
        px = "-" if r["px_share"] is None else f"{r['px_share']:.3f}"
        out.append(f"| {r['plant']} | {r['fruit']} | {r['cls']} | {r['share']:.3f} | {r['surface']:.3f} | {r['observed']:.1f} | "
                   f"{px} | {r['views']} | {r['gate'] or 'passes'} |")
    return out + [""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common_args(ap, ["tuning", "dense-tuning"], "processes side by side")
    ap.add_argument("--depths", nargs="+", default=["ideal"], choices=["ideal", "stereo"])
    a = ap.parse_args()
    runs = first_look_runs(a, report, _row, "bench_surface_colour")
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the tables were written.", "",
             "`benchmarks/bench_surface_colour.py`: the map's coloured surface share (`Fruit.surface_coloured_share`, "
             "`surface_coloured_share` in map.json): each view's mask pixels (an even sample of 400 at most, red to orange or not, "
             "OpenCV hue under 22 or over 165) cast onto the fused fruit's sphere, in 10 bands of equal area about the vertical "
             "outside the calyx's cap, a band no view saw taking the nearest seen band's share (`p2ag.mapping.surface_colour`). "
             "Against the simulator's true coloured share, on which the class is cut (ripe at 0.90). The shipped pipeline, gate "
             "and pick model, the first look of each plant. Tuning plants only.", ""]
    for s in sorted(SETS):
        for d in ("ideal", "stereo"):
            if report(s, d).exists():
                lines += lines_for(s, d)
    publish(lines, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
