"""The pick gate's surface checks in the whole harvest loop on TUNING plants, then the section "Harvest: the
gate's check of the fruit's surface, its shoulders seen (tuning plants)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_shoulders.py [--variants shipped surface surface+thr040 ...]
        [--sets tuning dense-tuning] [--depths ideal stereo] [--jobs 2] [--force] [--kept] [--no-results]

Variants (everything else the shipped pipeline, gate and pick model):

- *before*: none of the surface checks, the pick threshold 0.50, no views floor (the gate and loop before them);
- *surface*: a fruit labelled ripe must have had its shoulders seen by some view (``PickGate.require_shoulders_seen``;
  the targeted look then looks from above) and at least 0.88 of its surface coloured
  (``PickGate.min_surface_coloured_share``; ``Fruit.surface_coloured_share``, ``p2ag.mapping.surface_colour``;
  ``benchmarks/bench_surface_colour.py`` shows the first looks the cut was chosen on);
- *shipped*: the shipped gate, pick threshold and map (after this benchmark's choice: *surface+rescue+thr040+floor*,
  and since 2026-12-25 the surface rescue's rot guard ``PickGate.surface_rescue_max_p_rotten``; the dark-patch check
  ``PickGate.max_dark_px_share`` is measured, not shipped (benchmarks/bench_dark_patches.py); *shipped-nodark*:
  neither (the shipped settings of the morning of 2026-12-25); *shipped-dark012-norotguard*: the dark-patch check at
  0.12 without the guard; *shipped-dark012*, *shipped-dark015*: both, the check at 0.12 or 0.15;
- *shoulders*: the shoulders rule alone; *share*: the 0.88 cut alone;
- *surface+thr040*: *surface* with the pick model's threshold 0.40 (0.50 shipped), which picked more but let
  half-ripe fruit through before (section "Harvest: the pick threshold 0.40 with the red-pixel check (tuning
  plants, not shipped)");
- *surface+floor*: *surface* with the map's views floor of a ripe fruit's radius across (``MapConfig.grip_views_floor``),
  which did so with stereo depth (section "Harvest: the gate's red-pixel check, views the image cuts off, and more
  approaches when the arm refuses (tuning plants)");
- *surface+thr040+floor*: both;
- *rescue*: a fruit labelled ripe that the classifier's checks stop passes them when at least 0.96 of its surface shows
  colour with its shoulders seen (``PickGate.surface_rescue_share``); *surface+rescue*, *surface+rescue+thr040*: with
  *surface*, and the threshold 0.40; *surface+rescue+thr040+floor*: and the views floor;
- *cut0.86*, *cut0.90*: *surface+rescue+thr040+floor* with the surface cut 0.86 or 0.90 instead of 0.88;
- *radius13*: *surface+rescue+thr040+floor* with the gate's smallest holding radius 1.3 cm instead of the gripper's
  1.25 cm (``PickGate.radius_range_m``);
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
RESCUE = 0.96
#: the gate, pick threshold and map before the surface checks: every variant but *shipped* starts from it
BASE_GATE = {"require_shoulders_seen": 0.0, "min_surface_coloured_share": 0.0, "surface_rescue_share": 0.0,
             "surface_rescue_max_p_rotten": 1.0, "max_dark_px_share": 1.0, "shoulders_lower_share": 2.0}
BASE_THRESHOLD = 0.50
BASE_OVERRIDES = {"map_grip_views_floor": False}
_S = {"require_shoulders_seen": 1.0, "min_surface_coloured_share": CUT}
_R = {"surface_rescue_share": RESCUE}
_F = {"map_grip_views_floor": True}
# variant: (gate changes, pick threshold or None, HarvestConfig overrides), over the BASE settings
VARIANTS: dict[str, tuple[dict, float | None, dict]] = {
    "before": ({}, None, {}),
    "shipped": ({}, None, {}),  # the shipped defaults, not the BASE
    # over the shipped defaults (the rescue's rot guard on, the dark-patch check off): without the guard (neither),
    # the dark-patch check at 0.12 without the guard, both at 0.12, both at 0.15
    "shipped-nodark": ({"surface_rescue_max_p_rotten": 1.0, "max_dark_px_share": 1.0, "shoulders_lower_share": 2.0}, None, {}),
    "shipped-dark012-norotguard": ({"surface_rescue_max_p_rotten": 1.0, "max_dark_px_share": 0.12}, None, {}),
    "shipped-dark012": ({"max_dark_px_share": 0.12}, None, {}),
    "shipped-dark015": ({"max_dark_px_share": 0.15}, None, {}),
    # the shipped settings with the shoulders rule's lower bound at 0.90 (PickGate.shoulders_lower_share; measured,
    # not shipped: benchmarks/bench_shoulders_lower.py)
    "shipped-lower090": ({"shoulders_lower_share": 0.90}, None, {}),
    # the shipped settings with more targeted looks: 5 a look (3 shipped), 2 unhelpful ones per fruit (1 shipped)
    "shipped-looks5": ({}, None, {"targeted_max_per_look": 5, "targeted_max_per_fruit": 2}),
    "shoulders": ({"require_shoulders_seen": 1.0}, None, {}),
    "share": ({"min_surface_coloured_share": CUT}, None, {}),
    "surface": (_S, None, {}),
    "surface+thr040": (_S, 0.40, {}),
    "surface+floor": (_S, None, _F),
    "surface+thr040+floor": (_S, 0.40, _F),
    "rescue": (_R, None, {}),
    "surface+rescue": ({**_S, **_R}, None, {}),
    "surface+rescue+thr040": ({**_S, **_R}, 0.40, {}),
    "surface+rescue+thr040+floor": ({**_S, **_R}, 0.40, _F),
    "cut0.86": ({**_S, **_R, "min_surface_coloured_share": 0.86}, 0.40, _F),
    "cut0.90": ({**_S, **_R, "min_surface_coloured_share": 0.90}, 0.40, _F),
    "radius13": ({**_S, **_R, "radius_range_m": (0.013, 0.05)}, 0.40, _F),
    "surface92": ({**_S, "min_surface_coloured_share": 0.92}, None, {}),
    "surface92+thr040": ({**_S, "min_surface_coloured_share": 0.92}, 0.40, {}),
}


def settings(variant: str) -> tuple[dict, float | None, dict]:
    """``(gate keys, pick threshold or None, HarvestConfig overrides)`` of ``variant``: its changes over the BASE
    settings (*shipped...*: over the shipped defaults)."""
    gate, threshold, overrides = VARIANTS[variant]
    if variant.startswith("shipped"):
        return gate, threshold, overrides
    return {**BASE_GATE, **gate}, BASE_THRESHOLD if threshold is None else threshold, {**BASE_OVERRIDES, **overrides}


def report_path(variant: str, set_name: str, depth: str) -> Path:
    return OUT / f"shoulders_{variant}_{set_name}_{depth}.json"


def variant_run(variant: str):
    """``(pick model, HarvestConfig overrides)`` of ``variant``: the shipped model with its gate and threshold set."""
    from p2ag.decision.pick import default_pick_model

    gate, threshold, overrides = settings(variant)
    model = default_pick_model()
    model = dataclasses.replace(model, gate=dataclasses.replace(model.gate, **gate),
                                threshold=model.threshold if threshold is None else threshold)
    return model, overrides


def harvest(variant: str, set_name: str, depth: str) -> str:
    model, overrides = variant_run(variant)
    return write_report(report_path(variant, set_name, depth), set_name, depth, overrides, model)


def label(variant: str) -> str:
    from p2ag.decision.pick import default_pick_model
    from p2ag.sim.config import HarvestConfig

    gate, threshold, overrides = settings(variant)
    shipped = default_pick_model()
    g = {k: gate.get(k, getattr(shipped.gate, k)) for k in BASE_GATE}
    floor = overrides.get("map_grip_views_floor", HarvestConfig().map_grip_views_floor)
    parts = [f"shoulders {'on' if g['require_shoulders_seen'] else 'off'}", f"surface share {g['min_surface_coloured_share']:g}",
             f"rescue {g['surface_rescue_share']:g}" + (f" under p rotten {g['surface_rescue_max_p_rotten']:g}"
                                                        if g['surface_rescue_share'] and g['surface_rescue_max_p_rotten'] < 1 else ""), f"pick threshold {shipped.threshold if threshold is None else threshold:.2f}",
             f"views floor {'on' if floor else 'off'}", f"dark patches {'off' if g['max_dark_px_share'] >= 1 else g['max_dark_px_share']}",
             f"shoulders' lower bound {'off' if g['shoulders_lower_share'] > 1 else g['shoulders_lower_share']}"]
    if "radius_range_m" in gate:
        parts.append(f"smallest radius {100 * gate['radius_range_m'][0]:g} cm")
    return f"{variant} ({', '.join(parts)})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=["before", "surface", "surface+thr040"], choices=list(VARIANTS))
    ap.add_argument("--depths", nargs="+", default=["ideal", "stereo"], choices=["ideal", "stereo"])
    ap.add_argument("--kept", action="store_true", help="tabulate the reports kept, run nothing")
    common_args(ap, ["tuning", "dense-tuning"])
    a = ap.parse_args()
    runs = [(v, s, d) for s in a.sets for d in SETS[s][3] if d in a.depths for v in a.variants]
    if a.kept:
        runs = [x for x in runs if report_path(*x).exists()]
    else:
        run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = [(label(v), s, json.loads(report_path(v, s, d).read_text())) for v, s, d in runs]
    intro = ("`benchmarks/bench_shoulders.py`: `p2ag eval harvest --no-baseline` with the shipped pipeline, gate and pick "
             "model but for what the variant sets; *shoulders on*: a fruit labelled ripe must have had its shoulders (the top band "
             "of its surface, round the calyx) seen by some view (`PickGate.require_shoulders_seen`; the targeted look "
             "then looks from above); *surface share*: at least that share of its surface coloured, its views' pixels laid "
             "onto its sphere (`PickGate.min_surface_coloured_share`, `Fruit.surface_coloured_share`); *rescue*: a fruit labelled "
             "ripe that the classifier's checks stop passes them with at least that share of its surface coloured and its "
             "shoulders seen (`PickGate.surface_rescue_share`). Tuning plants only. "
             "Reports: out/bench/shoulders_VARIANT_SET_DEPTH.json.")
    publish_table(intro, rows, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
