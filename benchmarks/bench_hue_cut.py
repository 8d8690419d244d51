"""Simulator: green skin stays green. The per-fruit hue draw cut to +-`Z_HUE_MAX` standard deviations
(`p2ag.sim.ripening`): how many fruit it changes, and the harvest on the tuning plants before / after;
then the section "Simulator: green skin stays green" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_hue_cut.py [--jobs 2] [--force] [--no-results]

*before*: the reports of `benchmarks/bench_approaches.py` for its *shipped* variant (run at commit 8d7a94b,
before the cut: out/bench/approaches_shipped_SET_DEPTH.json); *after*: the same runs with this checkout
(out/bench/huecut_SET_DEPTH.json). The sets are bench_approaches.py's tuning sets.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_approaches import SETS, run_one  # noqa: E402
from bench_harvest_losses import OUT  # noqa: E402  (sets MUJOCO_GL too)
from harvest_table import publish, table  # noqa: E402
from results_md import machine_line  # noqa: E402

SECTION = "Simulator: green skin stays green"
TUNING = ("tuning", "dense-tuning")


def cut_fruit() -> dict:
    """The fruit whose hue draw the cut changes, over the tuning and pick-training plants."""
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.ripening import GREEN_HSV, PER_FRUIT_SD, Z_HUE_MAX

    ranges = {"tuning 200..299": (range(200, 300), "normal"), "dense tuning 2200..2249": (range(2200, 2250), "dense"),
              "pick training 1000..1119": (range(1000, 1120), "normal")}
    out = {}
    for name, (seeds, foliage) in ranges.items():
        n, cut = 0, Counter()
        for s in seeds:
            for f in generate_plant(s, foliage=foliage).fruits:
                n += 1
                if abs(f.colour.z_hue) >= Z_HUE_MAX - 1e-12:
                    cut[f.cls] += 1
        out[name] = {"fruit": n, "cut": dict(cut)}
    out["z_hue_max"] = float(Z_HUE_MAX)
    out["green_hue"] = float(GREEN_HSV[0])
    spread = PER_FRUIT_SD["h_green"] * Z_HUE_MAX
    out["green_hue_at_cut"] = [round(GREEN_HSV[0] - spread, 2), round(GREEN_HSV[0] + spread, 2)]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--no-results", action="store_true")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    args = ap.parse_args()
    cells, jobs = [], []
    for set_name in TUNING:
        for depth in SETS[set_name][3]:
            before = OUT / f"approaches_shipped_{set_name}_{depth}.json"
            after = OUT / f"huecut_{set_name}_{depth}.json"
            cells.append((set_name, before, after))
            if args.force or not after.exists():
                jobs.append(("shipped", set_name, depth, after))
    if jobs:
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for path, wall in pool.map(run_one, jobs):
                print(f"  {path.name}: {wall:.0f} s", flush=True)
    counts = cut_fruit()
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             "`benchmarks/bench_hue_cut.py`. The simulator shifts each fruit's skin hue by its own standard-normal "
             "draw (green skin: 4.5 OpenCV hue units per standard deviation, `p2ag.sim.ripening.PER_FRUIT_SD`); the draw "
             f"is now cut to +-{counts['z_hue_max']:g} (`Z_HUE_MAX`, after the draw, so every other draw and the plants' "
             f"geometry stay as they were): a green skin's hue stays within {counts['green_hue_at_cut'][0]:g}.."
             f"{counts['green_hue_at_cut'][1]:g} (mature green {counts['green_hue']:g}). Fruit whose draw the cut changes: "
             + "; ".join(f"{k}: {sum(v['cut'].values())} of {v['fruit']} "
                         f"({', '.join(f'{n} {c}' for c, n in sorted(v['cut'].items())) or 'none'})"
                         for k, v in counts.items() if isinstance(v, dict)) + ".", "",
             "The harvest (`p2ag eval harvest --no-baseline`, shipped models; *before*: bench_approaches.py's *shipped* "
             "rows, the code before the cut; *after*: this checkout), tuning plants:", "",
             *table([(label, SETS[set_name][6], json.loads(path.read_text()))
                     for set_name, before, after in cells for label, path in (("before", before), ("after", after))])]
    publish(lines, args.note, SECTION, write=not args.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
