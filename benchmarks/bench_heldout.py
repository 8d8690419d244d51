"""The final check on HELD-OUT plants of a gate and loop change chosen on tuning plants, then the section
"Harvest: held-out plants 3100..3149 and dense 3600..3629 with the gate's surface checks (issues 19 and 22)" of
docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_heldout.py [--variants shipped before] [--jobs 2] [--no-results]

Variants as in benchmarks/bench_shoulders.py (*shipped*: the shipped gate, pick threshold and map; *before*: the
gate and loop before the surface checks). Plants: 3100..3149 (normal, ideal and stereo depth) and 3600..3629
(dense, NBV 8 views, ideal depth), held out in benchmarks/seeds.py: no diagnosis or tuning script runs them, and
this one only measures (run it once, after the choice). Reports: out/bench/heldout_VARIANT_SEED_DEPTH.json, reused
unless --force.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from bench_map_radius_harvest import run_missing, write_report  # noqa: E402
from bench_shoulders import VARIANTS, label, variant_run  # noqa: E402
from harvest_table import publish_table  # noqa: E402
from seeds import held_out  # noqa: E402

SECTION = "Harvest: held-out plants 3100..3149 and dense 3600..3629 with the gate's surface checks (issues 19 and 22)"
# name: first seed, plants, foliage, depth modes, viewpoints, max views
RANGES = {"held-out": (3100, 50, "normal", ("ideal", "stereo"), "quarter-sphere", None),
          "held-out dense": (3600, 30, "dense", ("ideal",), "nbv", 8)}


def report_path(variant: str, range_name: str, depth: str) -> Path:
    return OUT / f"heldout_{variant}_{RANGES[range_name][0]}_{depth}.json"


def harvest(variant: str, range_name: str, depth: str) -> str:
    model, overrides = variant_run(variant)
    return write_report(report_path(variant, range_name, depth), range_name, depth, overrides, model, sets=RANGES)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=["shipped", "before"], choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2, help="runs side by side (processes)")
    ap.add_argument("--force", action="store_true", help="run again even where a report is kept")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    a = ap.parse_args()
    for seed, plants, *_ in RANGES.values():
        if not held_out(seed, plants):
            sys.exit(f"bench_heldout: error: plants {seed}..{seed + plants - 1} are not held out in benchmarks/seeds.py")
    runs = [(v, r, d) for v in a.variants for r in RANGES for d in RANGES[r][3]]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = [(label(v), r, json.loads(report_path(v, r, d).read_text())) for v, r, d in runs]  # the table adds the seeds
    intro = ("`benchmarks/bench_heldout.py`: `p2ag eval harvest --no-baseline` on held-out plants 3100..3149 (normal, ideal "
             "and stereo depth) and 3600..3629 (dense, NBV 8 views, ideal depth), each variant run once after the choice on "
             "tuning plants (variants of benchmarks/bench_shoulders.py). These plants were used for no choice. Reports: "
             "out/bench/heldout_VARIANT_SEED_DEPTH.json.")
    publish_table(intro, rows, a.note, SECTION, write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
