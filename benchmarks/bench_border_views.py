"""Changes to the harvest loop on TUNING plants, alone and together, then the section "Harvest: the gate's
red-pixel check, views the image cuts off, and more approaches when the arm refuses (tuning plants)" of
docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_border_views.py [--variants before border alternatives both pixels
        pixels+alternatives views-floor] [--sets tuning dense-tuning] [--jobs 2] [--force] [--no-results]

Three gate and loop changes, each variant setting all three (``before`` none, ``both`` border and alternatives):

- *pixels*: the pick gate's check of the masks' red pixels (``PickGate.min_coloured_px_share`` 0.5;
  ``benchmarks/bench_coloured_pixels.py`` shows the first looks it was chosen on);
- *border*: the pick gate leaves a view whose mask comes within 1 px of the image's edge out of its least
  ripe view's check (``PickGate.min_view_border_px`` 2; ``FruitObservation.border_px``): the image cuts that
  fruit off, and the part left in it may be the green shoulders;
- *alternatives*: when the arm refuses a plan, the loop tries up to 16 of the policy's other approach
  directions to the fruit before it drops it, instead of 4 (``HarvestLoop.max_alternatives``, set through
  ``HarvestConfig.max_alternatives``).

And one map control over the shipped gate and loop:

- *views-floor*: where the spheroid fit is refused, a ripe fruit's radius across is the median of its views' own
  radii when that is larger (``MapConfig.grip_views_floor``, through ``HarvestConfig.map_grip_views_floor``).

Everything else is the shipped pipeline, gate and pick model. Sets as in bench_map_radius_harvest.py
(``tuning``: plants 200..299, ideal and stereo depth; ``dense-tuning``: dense plants 2200..2249, NBV 8, ideal).
Reports: out/bench/border_VARIANT_SET_DEPTH.json, reused unless --force.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import SETS, common_args, run_missing, write_report  # noqa: E402  (the same plant sets)
from harvest_table import publish_table  # noqa: E402

SECTION = ("Harvest: the gate's red-pixel check, views the image cuts off, and more approaches when the arm refuses "
           "(tuning plants)")
# variant: (gate min_view_border_px, loop max_alternatives, gate min_coloured_px_share)
VARIANTS = {"before": (0.0, 4, 0.0), "border": (2.0, 4, 0.0), "alternatives": (0.0, 16, 0.0), "both": (2.0, 16, 0.0),
            "pixels": (0.0, 4, 0.5), "pixels+alternatives": (0.0, 16, 0.5)}
#: variants over the shipped gate and loop with a map control (HarvestConfig fields)
MAP_VARIANTS = {"views-floor": {"map_grip_views_floor": True}}


def report_path(variant: str, set_name: str, depth: str) -> Path:
    return OUT / f"border_{variant}_{set_name}_{depth}.json"


def harvest(variant: str, set_name: str, depth: str) -> str:
    from p2ag.decision.pick import default_pick_model

    if variant in MAP_VARIANTS:
        return write_report(report_path(variant, set_name, depth), set_name, depth, MAP_VARIANTS[variant], default_pick_model())
    border_px, alternatives, px_share = VARIANTS[variant]
    model = default_pick_model()
    model = dataclasses.replace(model, gate=dataclasses.replace(model.gate, min_view_border_px=border_px,
                                                                min_coloured_px_share=px_share))
    return write_report(report_path(variant, set_name, depth), set_name, depth, {"max_alternatives": alternatives}, model)


def shipped_variant() -> str | None:
    from p2ag.decision.pick import default_pick_model
    from p2ag.sim.config import HarvestConfig

    gate = default_pick_model().gate
    now = (gate.min_view_border_px, HarvestConfig().max_alternatives, gate.min_coloured_px_share)
    return next((k for k, v in VARIANTS.items() if v == now), None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS) + list(MAP_VARIANTS), choices=[*VARIANTS, *MAP_VARIANTS])
    common_args(ap, ["tuning", "dense-tuning"])
    a = ap.parse_args()
    runs = [(v, s, d) for s in a.sets for d in SETS[s][3] for v in a.variants]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    shipped = shipped_variant()
    rows = []
    for v, s, d in runs:
        if v in MAP_VARIANTS:
            label = f"{v} (shipped gate and loop; {', '.join(f'{k} {x}' for k, x in MAP_VARIANTS[v].items())})"
        else:
            b, n, c = VARIANTS[v]
            label = f"{v} (border {b:g} px, {n} alternatives, red pixels {c:g}){' (shipped)' if v == shipped else ''}"
        rows.append((label, s, json.loads(report_path(v, s, d).read_text())))
    intro = ("`benchmarks/bench_border_views.py`: `p2ag eval harvest --no-baseline` with the shipped pipeline and pick "
             "model; *pixels*: a fruit labelled ripe must show at least 0.5 of red-to-orange pixels over its masks "
             "(area-weighted; `PickGate.min_coloured_px_share`); *border*: the gate's least ripe view's check leaves out views whose mask comes within 1 px of the "
             "image's edge (`PickGate.min_view_border_px` 2); *alternatives*: the loop tries up to 16 other approach "
             "directions when the arm refuses a plan, not 4 (`HarvestConfig.max_alternatives`). Tuning plants only. "
             "Reports: out/bench/border_VARIANT_SET_DEPTH.json.")
    publish_table(intro, rows, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
