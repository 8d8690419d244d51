"""The pick gate's surface checks in the whole harvest loop on TUNING plants, then the section "Harvest: the
gate's check of the fruit's surface, its shoulders seen (tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_shoulders.py [--variants shipped surface surface+thr040 ...]
        [--sets tuning dense-tuning] [--jobs 2] [--force] [--no-results]

Variants (everything else the shipped pipeline, gate and pick model):

- *shipped*: as shipped (read from the shipped gate, so after a change it is the new default);
- *surface*: a fruit labelled ripe must have had its shoulders seen by some view (``PickGate.require_shoulders_seen``;
  the targeted look then looks from above) and at least 0.88 of its surface coloured
  (``PickGate.min_surface_coloured_share``; ``Fruit.surface_coloured_share``, ``p2ag.mapping.surface_colour``;
  ``benchmarks/bench_surface_colour.py`` shows the first looks the cut was chosen on);
- *shoulders*: the shoulders rule alone; *share*: the 0.88 cut alone;
- *surface+thr040*: *surface* with the pick model's threshold 0.40 (0.50 shipped), which picked more but let
  half-ripe fruit through before (section "Harvest: the pick threshold 0.40 with the red-pixel check (tuning
  plants, not shipped)");
- *surface+floor*: *surface* with the map's views floor of a ripe fruit's radius across (``MapConfig.grip_views_floor``),
  which did so with stereo depth (section "Harvest: the gate's red-pixel check, views the image cuts off, and more
  approaches when the arm refuses (tuning plants)");
- *surface+thr040+floor*: both;
- *surface92*, *surface92+thr040*: as *surface*, *surface+thr040* with the cut 0.92 instead of 0.88.

Sets as in bench_map_radius_harvest.py (``tuning``: plants 200..299, ideal and stereo depth; ``dense-tuning``: dense
plants 2200..2249, NBV 8, ideal). Reports: out/bench/shoulders_VARIANT_SET_DEPTH.json, reused unless --force.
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

SECTION = "Harvest: the gate's check of the fruit's surface, its shoulders seen (tuning plants)"
CUT = 0.88
# variant: (gate changes, pick threshold or None, HarvestConfig overrides)
VARIANTS: dict[str, tuple[dict, float | None, dict]] = {
    "shipped": ({}, None, {}),
    "shoulders": ({"require_shoulders_seen": 1.0}, None, {}),
    "share": ({"min_surface_coloured_share": CUT}, None, {}),
    "surface": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": CUT}, None, {}),
    "surface+thr040": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": CUT}, 0.40, {}),
    "surface+floor": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": CUT}, None, {"map_grip_views_floor": True}),
    "surface+thr040+floor": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": CUT}, 0.40,
                             {"map_grip_views_floor": True}),
    "surface92": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": 0.92}, None, {}),
    "surface92+thr040": ({"require_shoulders_seen": 1.0, "min_surface_coloured_share": 0.92}, 0.40, {}),
}


def report_path(variant: str, set_name: str, depth: str) -> Path:
    return OUT / f"shoulders_{variant}_{set_name}_{depth}.json"


def harvest(variant: str, set_name: str, depth: str) -> str:
    from p2ag.decision.pick import default_pick_model

    gate, threshold, overrides = VARIANTS[variant]
    model = default_pick_model()
    model = dataclasses.replace(model, gate=dataclasses.replace(model.gate, **gate),
                                threshold=model.threshold if threshold is None else threshold)
    return write_report(report_path(variant, set_name, depth), set_name, depth, overrides, model)


def label(variant: str) -> str:
    from p2ag.decision.pick import default_pick_model

    gate, threshold, overrides = VARIANTS[variant]
    shipped = default_pick_model()
    parts = [f"shoulders {'on' if gate.get('require_shoulders_seen', shipped.gate.require_shoulders_seen) else 'off'}",
             f"surface share {gate.get('min_surface_coloured_share', shipped.gate.min_surface_coloured_share):g}",
             f"pick threshold {shipped.threshold if threshold is None else threshold:.2f}"]
    parts += [f"{k} {v}" for k, v in overrides.items()]
    return f"{variant} ({', '.join(parts)})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=["shipped", "surface", "surface+thr040"], choices=list(VARIANTS))
    ap.add_argument("--depths", nargs="+", default=["ideal", "stereo"], choices=["ideal", "stereo"])
    common_args(ap, ["tuning", "dense-tuning"])
    a = ap.parse_args()
    runs = [(v, s, d) for s in a.sets for d in SETS[s][3] if d in a.depths for v in a.variants]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = [(label(v), s, json.loads(report_path(v, s, d).read_text())) for v, s, d in runs]
    intro = ("`benchmarks/bench_shoulders.py`: `p2ag eval harvest --no-baseline` with the shipped pipeline, gate and pick "
             "model but for what the variant sets; *shoulders on*: a fruit labelled ripe must have had its shoulders (the top band "
             "of its surface, round the calyx) seen by some view (`PickGate.require_shoulders_seen`; the targeted look "
             "then looks from above); *surface share*: at least that share of its surface coloured, its views' pixels laid "
             "onto its sphere (`PickGate.min_surface_coloured_share`, `Fruit.surface_coloured_share`). Tuning plants only. "
             "Reports: out/bench/shoulders_VARIANT_SET_DEPTH.json.")
    publish_table(intro, rows, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
