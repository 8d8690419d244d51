"""The final check on HELD-OUT plants of a gate and loop change chosen on tuning plants, then the section
"Harvest: held-out plants S..S+49 and dense D..D+29 TITLE (issues 19 and 22)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_heldout.py [--seed 3100] [--dense-seed 3600] [--variants shipped before]
        [--title "with the gate's surface checks"] [--jobs 2] [--no-results]

Variants as in benchmarks/bench_shoulders.py (*shipped*: the shipped gate, pick threshold and map; *before*: the
gate and loop before the surface checks; *shipped-nodark*: the shipped ones without the dark-patch check). Plants:
S..S+49 (normal, ideal and stereo depth) and D..D+29 (dense, NBV 8 views, ideal depth), held out in
benchmarks/seeds.py: no diagnosis or tuning script runs them, and this one only measures (run each range once,
after the choice; 3100 / 3600 on 2026-12-25 with the surface checks, 3200 / 3700 on 2026-12-25 with the dark-patch
check at 0.12, 3300 / 3800 on 2026-12-25 with it at 0.15, 3400 / 3900 on 2026-12-25 with the rescue's rot guard alone,
as shipped). Reports: out/bench/heldout_VARIANT_SEED_DEPTH.json, reused unless --force.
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

# name: first seed (the default of --seed, --dense-seed), plants, foliage, depth modes, viewpoints, max views
RANGES = {"held-out": (3100, 50, "normal", ("ideal", "stereo"), "quarter-sphere", None),
          "held-out dense": (3600, 30, "dense", ("ideal",), "nbv", 8)}


def section(title: str, ranges: dict) -> str:
    (s, n), (d, m) = ranges["held-out"][:2], ranges["held-out dense"][:2]
    return f"Harvest: held-out plants {s}..{s + n - 1} and dense {d}..{d + m - 1} {title} (issues 19 and 22)"


def report_path(variant: str, range_name: str, depth: str, first: int) -> Path:
    return OUT / f"heldout_{variant}_{first}_{depth}.json"


def harvest(variant: str, range_name: str, depth: str, first: int) -> str:
    """The report of ``variant`` on the range ``range_name`` of :data:`RANGES` starting at plant ``first``."""
    model, overrides = variant_run(variant)
    sets = {range_name: (first, *RANGES[range_name][1:])}
    return write_report(report_path(variant, range_name, depth, first), range_name, depth, overrides, model, sets=sets)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=3100, help="first of the 50 normal held-out plants")
    ap.add_argument("--dense-seed", type=int, default=3600, help="first of the 30 dense held-out plants")
    ap.add_argument("--title", default="with the gate's surface checks", help="what the section's title says was checked")
    ap.add_argument("--variants", nargs="+", default=["shipped", "before"], choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2, help="runs side by side (processes)")
    ap.add_argument("--force", action="store_true", help="run again even where a report is kept")
    ap.add_argument("--no-results", action="store_true", help="do not write docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    a = ap.parse_args()
    ranges = {"held-out": (a.seed, *RANGES["held-out"][1:]), "held-out dense": (a.dense_seed, *RANGES["held-out dense"][1:])}
    for seed, plants, *_ in ranges.values():
        if not held_out(seed, plants):
            sys.exit(f"bench_heldout: error: plants {seed}..{seed + plants - 1} are not held out in benchmarks/seeds.py")
    runs = [(v, r, d, ranges[r][0]) for v in a.variants for r in ranges for d in ranges[r][3]]
    run_missing(runs, report_path, harvest, a.force, a.jobs)
    rows = [(label(v), r, json.loads(report_path(v, r, d, first).read_text())) for v, r, d, first in runs]  # the table adds the seeds
    (s, n), (d, m) = ranges["held-out"][:2], ranges["held-out dense"][:2]
    intro = (f"`benchmarks/bench_heldout.py --seed {s} --dense-seed {d}`: `p2ag eval harvest --no-baseline` on held-out plants "
             f"{s}..{s + n - 1} (normal, ideal and stereo depth) and {d}..{d + m - 1} (dense, NBV 8 views, ideal depth), each variant run once after the choice on "
             "tuning plants (variants of benchmarks/bench_shoulders.py). These plants were used for no choice. Reports: "
             "out/bench/heldout_VARIANT_SEED_DEPTH.json.")
    publish_table(intro, rows, a.note, section(a.title, ranges), write=not a.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
