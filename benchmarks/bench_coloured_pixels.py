"""The pick gate's check of the masks' red pixels (``PickGate.min_coloured_px_share``) on TUNING plants, then the
section "Harvest: the gate's check of the masks' red pixels (tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_coloured_pixels.py [--sets tuning dense-tuning] [--jobs 2]

The first look of every plant (the shipped pipeline and gate, ideal depth), every map fruit
labelled ripe matched to its true fruit: its area-weighted share of red-to-orange pixels over its views
(``FruitObservation.coloured_px_share``) by truth: ripe and reachable, half-ripe; out/bench/coloured_px_SET.json.
The check in the whole loop: ``benchmarks/bench_border_views.py`` (variants ``pixels``, ``pixels+alternatives``).
Sets as in bench_map_radius_harvest.py. Refuses held-out plants.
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
from bench_map_radius_harvest import SETS, common_args, write_first_looks  # noqa: E402
from harvest_table import publish  # noqa: E402
from results_md import machine_line  # noqa: E402
from seeds import held_out  # noqa: E402

LOOP_SECTION = ("Harvest: the gate's red-pixel check, views the image cuts off, and more approaches when the arm refuses "
                "(tuning plants)")
SECTION = "Map fruit labelled ripe: the share of red pixels in their masks (first looks, tuning plants)"


def _row(f, g, share: float, choice) -> dict | None:
    if f.label != "ripe":
        return None
    return {"fruit": g.id, "cls": g.cls, "ripe_reachable": g.ripe_reachable, "share": round(share, 3),
            "p_ripe": round(float(f.label_probs.get("ripe", 0.0)), 3),
            "gate": None if choice.decision is None else choice.decision.gated.get(f.id), "px_share": f.coloured_px_share,
            "views": {o.view: [round(float(o.label_probs.get("ripe", 0.0)), 3),
                               None if o.coloured_px_share is None else round(o.coloured_px_share, 3)]
                      for o in f.observations if o.label_probs}}


def first_look_lines(set_name: str) -> list[str]:
    rows = json.loads((OUT / f"coloured_px_{set_name}.json").read_text())
    seed, plants = SETS[set_name][:2]
    rr = [r["px_share"] for r in rows if r["ripe_reachable"] and r["px_share"] is not None]
    q = np.quantile(rr, [0.0, 0.01, 0.05, 0.5]) if rr else [float("nan")] * 4
    out = [f"*{set_name}* ({seed}..{seed + plants - 1}, first looks): {len(rr)} ripe reachable fruit labelled ripe: red pixel share "
           f"minimum {q[0]:.3f}, 1 % {q[1]:.3f}, 5 % {q[2]:.3f}, median {q[3]:.3f}. Half-ripe fruit labelled ripe (share of red pixels; "
           "true coloured share; the shipped gate's verdict):", ""]
    out += ["| plant | fruit | true coloured share | fused p_ripe | red pixel share | gate | views: p_ripe, red pixel share |",
            "|---|---|---|---|---|---|---|"]
    for r in sorted((r for r in rows if r["cls"] == "half_ripe"), key=lambda r: (r["px_share"] is None, r["px_share"] or 0)):
        px = "-" if r["px_share"] is None else f"{r['px_share']:.3f}"
        views = "; ".join(f"{v} {p:.2f}, {'-' if c is None else f'{c:.2f}'}" for v, (p, c) in r["views"].items())
        out.append(f"| {r['plant']} | {r['fruit']} | {r['share']:.3f} | {r['p_ripe']:.3f} | {px} | {r['gate'] or 'passes'} | {views} |")
    return out + [""]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common_args(ap, ["tuning", "dense-tuning"], "processes side by side")
    a = ap.parse_args()
    for s in a.sets:
        if held_out(SETS[s][0], SETS[s][1]):
            sys.exit("bench_coloured_pixels: error: held-out plants are not for tuning")
    for s in a.sets:
        print(f"wrote {write_first_looks(OUT / f'coloured_px_{s}.json', s, _row, jobs=a.jobs)}", flush=True)
    from p2ag.decision.pick import PickGate

    cut = PickGate().min_coloured_px_share
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the tables were written.", "",
             "`benchmarks/bench_coloured_pixels.py`: the pick gate's check of the masks' red pixels: a fruit labelled ripe must "
             f"show at least {cut:g} of red-to-orange pixels (OpenCV hue under 22 or over 165) over its views' masks, weighted "
             "by mask area (`PickGate.min_coloured_px_share`; the pipeline measures `coloured_px_share` per mask beside the "
             "label). The shipped pipeline, gate and pick model otherwise; the gate's verdicts below are the shipped gate's, check included. "
             "Tuning plants only; the check in the whole loop: section \"" + LOOP_SECTION + "\".", ""]
    for s in sorted(SETS):
        if (OUT / f"coloured_px_{s}.json").exists():
            lines += first_look_lines(s)
    publish(lines, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
