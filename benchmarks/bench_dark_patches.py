"""The pick gate's dark-patch check (``PickGate.max_dark_px_share``) on TUNING plants' first looks, then the section
"Harvest: rotten fruit labelled ripe, the gate's dark-patch check" of docs/RESULTS.md (with the loop's rows of
benchmarks/bench_shoulders.py, variants *shipped-nodark*, *shipped-dark012-norotguard*, *shipped*, *shipped-dark012* and
*shipped-dark015*, where they are kept).

    .venv/bin/python benchmarks/bench_dark_patches.py [--sets tuning350 dense-tuning2250] [--depths ideal stereo] [--jobs 2]

A rotten simulated fruit is as red as a ripe one between its dark brown patches (a quarter to a half of its skin),
and the classifier can call it ripe. Every view's mask keeps an even sample of its pixels with their colour; a
skin pixel (not the sepals' green, leaves or highlights) is dark under 0.4 of the 90th percentile of the skin's
HSV value (``p2ag.classification.features.dark_skin_share``), and a map fruit's share is the median over its views
(``Fruit.dark_px_share``, ``dark_px_share`` in map.json). The first look of every plant (the shipped pipeline, gate
and pick model), every map fruit matched to a true ripe, rotten or half-ripe fruit: its share, its label, the shipped
gate's verdict and the verdict without the check; out/bench/dark_patches_SET_DEPTH.json. The tables: the share's
spread per class, how many fruit of each class a cut c refuses, and every rotten fruit labelled ripe. Sets as in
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

SECTION = "Harvest: rotten fruit labelled ripe, the gate's dark-patch check"
CUTS = (0.08, 0.10, 0.12, 0.15, 0.20)
CLASSES = ("ripe", "rotten", "half_ripe")
#: the cut the first looks' gate column is taken at (the check is not shipped: PickGate.max_dark_px_share 1)
CHECK = 0.15


def _row(f, g, share: float, choice) -> dict | None:
    import dataclasses

    from p2ag.decision.pick import default_pick_model

    if g.cls not in CLASSES:
        return None
    shipped = default_pick_model().gate
    gate = dataclasses.replace(shipped, max_dark_px_share=CHECK)
    without = dataclasses.replace(shipped, max_dark_px_share=1.0)
    return {"fruit": g.id, "cls": g.cls, "ripe_reachable": g.ripe_reachable, "label": f.label,
            "dark": f.dark_px_share, "per_view": [o.dark_px_share for o in f.observations],
            "gate": gate.reason(f) if f.label == "ripe" else None,
            "gate_without": without.reason(f) if f.label == "ripe" else None}


def report(set_name: str, depth: str) -> Path:
    return OUT / f"dark_patches_{set_name}_{depth}.json"


def lines_for(set_name: str, depth: str) -> list[str]:
    rows = [r for r in json.loads(report(set_name, depth).read_text()) if r["dark"] is not None]
    seed, plants = SETS[set_name][:2]
    out = [f"*{set_name}* ({seed}..{seed + plants - 1}, {depth} depth, first looks): map fruit matched to a true fruit of "
           "the class, the map's dark share (the median over its views):", "",
           "| class | fruit | median | 95 % | largest | " + " | ".join(f"over {c:.2f}" for c in CUTS) + " |",
           "|---|---|---|---|---|" + "---|" * len(CUTS)]
    for cls in CLASSES:
        d = np.array([r["dark"] for r in rows if r["cls"] == cls])
        if not len(d):
            continue
        out.append(f"| {cls} | {len(d)} | {np.median(d):.3f} | {np.quantile(d, 0.95):.3f} | {d.max():.3f} | "
                   + " | ".join(str(int((d > c).sum())) for c in CUTS) + " |")
    wrong = [r for r in rows if r["label"] == "ripe" and r["cls"] != "ripe"]
    ripe = [r for r in rows if r["label"] == "ripe" and r["cls"] == "ripe" and r["ripe_reachable"]]
    stopped = [r for r in ripe if r["gate"] and not r["gate_without"]]
    out += ["", f"Labelled ripe: {len(ripe)} ripe reachable fruit, of which the check at {CHECK:.2f} stops {len(stopped)} that "
            f"the gate would otherwise pass; {len(wrong)} rotten or half-ripe fruit:", "",
            f"| plant | fruit | class | dark share | per view | gate without the check (shipped) | gate with it at {CHECK:.2f} |", "|---|---|---|---|---|---|---|"]
    for r in sorted(wrong, key=lambda r: (r["cls"], -r["dark"])) + stopped:
        views = ", ".join("-" if v is None else f"{v:.2f}" for v in r["per_view"])
        out.append(f"| {r['plant']} | {r['fruit']} | {r['cls']} | {r['dark']:.3f} | {views} | {r['gate_without'] or 'passes'} | "
                   f"{r['gate'] or 'passes'} |")
    return out + [""]


LOOP_VARIANTS = (("shipped-nodark", "neither"), ("shipped-dark012-norotguard", "the dark-patch check at 0.12"),
                 ("shipped", "the rot guard (shipped)"), ("shipped-dark012", "both, the dark-patch check at 0.12"),
                 ("shipped-dark015", "both, at 0.15"))


def loop_lines() -> list[str]:
    """The loop's rows (benchmarks/bench_shoulders.py: the shipped settings without the dark-patch check and the
    rescue's rot guard, with the check at 0.12 only, with both at 0.12, with both at 0.15), those kept, for every
    set with at least two of them."""
    from bench_shoulders import report_path

    out = []
    for s in sorted(SETS):
        for d in SETS[s][3]:
            paths = [(name, report_path(v, s, d)) for v, name in LOOP_VARIANTS if report_path(v, s, d).exists()]
            if len(paths) < 2:
                continue
            for name, p in paths:
                h = json.loads(p.read_text())
                hv = h["harvest"]
                if not out:
                    out += ["The whole loop (`benchmarks/bench_shoulders.py --variants shipped-nodark "
                            "shipped-dark012-norotguard shipped shipped-dark012 shipped-dark015`: the shipped settings without "
                            "the dark-patch check and the surface rescue's rot guard `PickGate.surface_rescue_max_p_rotten`, "
                            "with the check at 0.12 only, with the guard only (shipped), with both at 0.12, with both at 0.15):", "",
                            "| set | depth | checks | picked ripe reachable | wrong picks (kinds) | below ripeness gate |",
                            "|---|---|---|---|---|---|"]
                kinds = ", ".join(f"{k} {v}" for k, v in sorted(hv.get("wrong_pick_kinds", {}).items())) or "-"
                out.append(f"| {s} | {d} | {name} | {hv['picked_ripe_reachable']} / {h['ripe_reachable']} | "
                           f"{hv['wrong_picks']} ({kinds}) | {hv['losses'].get('below_ripeness_gate', 0)} |")
    return out + [""] if out else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common_args(ap, ["tuning350", "dense-tuning2250"], "processes side by side")
    ap.add_argument("--depths", nargs="+", default=["ideal", "stereo"], choices=["ideal", "stereo"])
    a = ap.parse_args()
    runs = first_look_runs(a, report, _row, "bench_dark_patches")
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the tables were written.", "",
             "`benchmarks/bench_dark_patches.py`: the map's dark share of a fruit's skin (`Fruit.dark_px_share`, "
             "`dark_px_share` in map.json): in each view's mask sample (400 pixels at most), the skin pixels (OpenCV hue "
             "under 40 or over 165, saturation 60 or more) whose HSV value is under 0.4 of the skin's 90th percentile "
             "(`p2ag.classification.features.dark_skin_share`), the median over the fruit's views. The simulator's rotten "
             "fruit carry dark brown patches over 25-55 % of their texture. The shipped pipeline, gate and pick model, the "
             "first look of each plant; the gate's check `PickGate.max_dark_px_share` (a fruit labelled ripe over the cut is "
             "refused, `below_ripeness_gate`) is measured, not shipped (notes below). Tuning plants only: the cut was chosen "
             "on these tables (0.12) and moved to 0.15 for a ripe fruit of tuning plant 514 that measured 0.13 in the loop.", ""]
    for s in sorted(SETS):
        for d in ("ideal", "stereo"):
            if report(s, d).exists():
                lines += lines_for(s, d)
    lines += loop_lines()
    publish(lines, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
