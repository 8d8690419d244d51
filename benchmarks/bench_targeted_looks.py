"""Harvest with and without targeted looks (p2ag.harvest.inspect: a look again at each fruit the map
is unsure of from the reachable pose with the clearest line of sight, and a blocked confirming look
taken again from such a pose), on crowded and normal plants; then the section "Harvest: targeted
looks on crowded plants" of docs/RESULTS.md (or the one ``--section`` names).

    .venv/bin/python benchmarks/bench_targeted_looks.py [--seed 6000] [--plants 10]
        [--cells dense/nbv normal/nbv normal/quarter-sphere] [--only on|off] [--from-json]
        [--tag NAME] [--section HEADING] [--note TEXT ...] [--min-refine-radius-share S]

Every cell is ``p2ag eval harvest --plants N --seed S --foliage F --viewpoints V --max-views 8
--no-baseline [--no-targeted-looks]`` (ideal depth, the shipped pipeline and pick model). Reports go
to out/bench/targeted_{on|off}_{foliage}_{source}_{seed}_{plants}[_{tag}].json; a cell whose report exists
is not rerun. Seeds: the targeted looks were tried on dense TUNING plants 2220, 2244, 2221, 2224,
2240, 2235, 2248 (benchmarks/diag_dense_harvest.py); the figures in docs/RESULTS.md are on held-out
plants 6000.. (viewpoint held-out, used for nothing else).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

from results_md import machine_line, update_section  # noqa: E402

LABEL = {"quarter-sphere": "fixed 4 (quarter sphere)", "nbv": "NBV, budget 8"}
LOSS_COLS = ("not_detected", "not_mapped", "labelled_not_ripe", "below_ripeness_gate", "too_little_support", "not_graspable",
             "rejected_by_pick_model", "no_clear_approach", "unreachable_plan", "dropped_at_confirming_look", "grasp_failed", "knocked_off", "loop_ended")


def pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def row(rep: dict, on: bool) -> str:
    h, t, m = rep["harvest"], rep.get("targeted") or {}, rep["map"]
    kinds = h.get("wrong_pick_kinds") or {}
    wrong = f"{h['wrong_picks']}" + (f" ({', '.join(f'{v} {k}' for k, v in kinds.items())})" if kinds else "")
    looks = f"{t.get('looks', 0)} ({t.get('posed', 0)} posed, {t.get('helped', 0)} helped); {t.get('confirm_second_looks', 0)}" if on else "-"
    losses = " | ".join(str(h["losses"].get(k, 0)) for k in LOSS_COLS)
    return (f"| {rep['foliage']} | {LABEL.get(rep['viewpoints'], rep['viewpoints'])} | {'on' if on else 'off'} | "
            f"{pct(h['success_rate'])} ({h['picked_ripe_reachable']} / {rep['ripe_reachable']}) | {h['attempts']} | {wrong} | "
            f"{h['knocked_off']} | {pct(rep['detection']['rate'])} ({rep['detection']['ripe_reachable_detected']} / "
            f"{rep['detection']['ripe_reachable']}) | {pct(m['precision'])} / {pct(m['recall'])} | {looks} | {losses} | {rep['cycle_s']['total_median']:.1f} | "
            f"{rep['wall_s']:.0f} |")


SECTION = "Harvest: targeted looks on crowded plants"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=6000)
    ap.add_argument("--plants", type=int, default=10)
    ap.add_argument("--cells", nargs="+", default=["dense/nbv", "normal/nbv", "normal/quarter-sphere"])
    ap.add_argument("--only", choices=("on", "off"), default=None, help="run only the cells with (on) or without (off) targeted looks")
    ap.add_argument("--from-json", action="store_true", help="only rebuild the section from the reports in out/bench")
    ap.add_argument("--note", action="append", default=[])
    ap.add_argument("--tag", default="", help="added to the report names (out/bench/targeted_..._TAG.json), to keep another "
                    "version's reports apart")
    ap.add_argument("--section", default=None,
                    help="the heading of the docs/RESULTS.md section to write (a new heading appends a section at the end; "
                    f"default {SECTION!r}); with --only, the section is written only when this is given")
    ap.add_argument("--min-refine-radius-share", type=float, default=None,
                    help="a control: the confirming look's min_refine_radius_share (HarvestConfig.confirm_min_refine_radius_share) for the cells run (0: the "
                    "grasp always moves to the close-up's centre, as before 2026-12-22); use with its own --tag")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    from p2ag.commands.evaluate import run_eval_harvest

    overrides = ({"confirm_min_refine_radius_share": args.min_refine_radius_share}
                 if args.min_refine_radius_share is not None else None)

    rows = []
    for cell in args.cells:
        foliage, source = cell.split("/")
        for on in (False, True):
            path = OUT / (f"targeted_{'on' if on else 'off'}_{foliage}_{source}_{args.seed}_{args.plants}"
                          + (f"_{args.tag}" if args.tag else "") + ".json")
            wanted = args.only is None or args.only == ("on" if on else "off")
            if not path.exists() and wanted and not args.from_json:
                t = time.perf_counter()
                print(f"eval harvest: {foliage}, {source}, targeted looks {'on' if on else 'off'}, "
                      f"seeds {args.seed}..{args.seed + args.plants - 1}, load {os.getloadavg()[0]:.1f}", flush=True)
                run_eval_harvest(path, args.plants, args.seed, "ideal", "pipeline", "default", baseline=False, foliage=foliage,
                                 viewpoints=source, max_views=8, targeted_looks=on, config_overrides=overrides)
                print(f"  {time.perf_counter() - t:.0f} s, load {os.getloadavg()[0]:.1f}", flush=True)
            if path.exists() and wanted:
                rows.append(row(json.loads(path.read_text()), on))
    if not rows or (args.only is not None and args.section is None):
        return 0
    load = os.getloadavg()
    body = [machine_line() + f" 2 CPU cores shared with other jobs (a segmenter training and other helpers' runs): load average "
            f"{load[0]:.1f} (1 min), {load[2]:.1f} (15 min) when the table was written; wall times are inflated.", "",
            f"`benchmarks/bench_targeted_looks.py --seed {args.seed} --plants {args.plants}`: `p2ag eval harvest --plants {args.plants} "
            f"--seed {args.seed} --foliage F --viewpoints V --max-views 8 --no-baseline [--no-targeted-looks]` (held-out plants "
            f"{args.seed}..{args.seed + args.plants - 1}; the targeted looks were tried on dense tuning plants 2220, 2244, 2221, 2224, "
            "2240, 2235, 2248 only), ideal depth, the shipped pipeline and pick model. *targeted*: looks again at the fruit the map is "
            "unsure of, confirms from the clearest pose when the one behind the pre-grasp pose looks at a leaf (and again from it "
            "when blocked), and opens the fingers to the target's silhouette radius (`p2ag.harvest.inspect`). *detected*: ripe "
            "reachable fruit in some view's segmentation of the source's views (the targeted looks' views not counted); *map*: the "
            "first look's map, the targeted looks' views included (they join it). *targeted looks*: "
            "their number over every cycle (those with a reachable pose of clear line of sight, those after which the gate passed "
            "the fruit); then the confirming looks taken again from a clear pose. Losses: the first reason each ripe reachable "
            "fruit was not picked (`harvest.losses`). Cycle: median seconds per cycle; wall: seconds for the cell.", "",
            "| foliage | views | targeted | harvest (picked / ripe reachable) | attempts | wrong picks | knocked off | "
            "detected (first look) | map precision / recall (first look) | targeted looks; confirming looks again | " + " | ".join(LOSS_COLS) + " | cycle s | wall s |",
            "|" + "---|" * (12 + len(LOSS_COLS)), *rows]
    body += [""] + [f"- {n}" for n in args.note]
    update_section(args.section or SECTION, "\n".join(body).rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
