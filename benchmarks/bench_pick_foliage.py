"""Does the pick model gain from crowded plants in its training data? The rows of ``p2ag train pick``
(one look per training plant, every map fruit matched to the truth) on normal and dense plants,
scored by the shipped extended model and by models fitted on normal rows only or on both (4 folds
by plant, out-of-fold probabilities: a plant's rows are scored by a model fitted without it); then
the section "Pick model: crowded plants in its training data (not shipped)" of docs/RESULTS.md.

    .venv/bin/python benchmarks/bench_pick_foliage.py [--seed 1000] [--plants 120] [--rows FILE] [--no-write]

The survey is ``p2ag train pick --plants N --seed S --perception pipeline,gt --depth ideal,stereo
--foliage normal,dense`` (``p2ag.commands.train.run_train_pick``'s rows: the foliage levels take
turns after a full round of perceptions and depth modes; dense plants are looked at as the harvest
looks at them, the four views then NBV views, budget 8). The rows are kept in
out/bench/pick_rows_{seed}_{plants}.json (``--rows`` reads such a file instead of surveying). Seeds:
training seeds (1000..1119 by default), outside every tuning and held-out range.

Counted on the rows the model really scores in the harvest: labelled ripe and past the pick gate
(a fruit the gate stops scores 0 whatever the model says; its features then carry no approach).
*should pick*: ripe, reachable, graspable, corridor clear (the training label); *wrong pick*: no
fruit, not ripe or not graspable (``p2ag.decision.train.is_wrong_pick``); *other*: the rest (ripe
and graspable, but blocked or out of reach by the truth). Each cell: how many of them score >= 0.5.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE.parent / "out" / "bench"

from results_md import machine_line, update_section  # noqa: E402

SECTION = "Pick model: crowded plants in its training data (not shipped)"
NO_APPROACH = -0.05  # fruit_features' clearance fill when no approach was ranked (the gate stopped the fruit)


def counts(rows: list[dict], p: np.ndarray) -> dict:
    from p2ag.decision.train import is_wrong_pick

    y = np.array([r["y"] for r in rows], int)
    wrong = np.array([is_wrong_pick(r) for r in rows], bool)
    other = (y == 0) & ~wrong
    ok = np.isfinite(p)
    hit = np.where(ok, p, -1.0) >= 0.5
    return {"pos": (int(hit[y == 1].sum()), int((y == 1).sum())), "wrong": (int(hit[wrong].sum()), int(wrong.sum())),
            "other": (int(hit[other].sum()), int(other.sum())),
            "acc": float(((hit == (y == 1))[ok]).mean()) if ok.any() else float("nan"), "rows": len(rows)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--plants", type=int, default=120)
    ap.add_argument("--rows", type=Path, default=None, help="a rows file written by an earlier run (no survey)")
    ap.add_argument("--no-write", action="store_true", help="print the table only")
    args = ap.parse_args()
    from p2ag.decision.pick import EXTENDED_FEATURES, default_pick_model
    from p2ag.decision.train import fit_models, out_of_fold_probabilities

    if args.rows is not None:
        if not args.rows.is_file():
            raise SystemExit(f"bench_pick_foliage: {args.rows}: no such rows file")
        rows = json.loads(args.rows.read_text())
        src = str(args.rows)
    else:
        from p2ag.commands.train import SURVEY_VIEWS
        from p2ag.sim.config import sim_pipeline
        from p2ag.sim.survey import collect_rows

        OUT.mkdir(parents=True, exist_ok=True)
        path = OUT / f"pick_rows_{args.seed}_{args.plants}.json"
        if path.exists():
            rows = json.loads(path.read_text())
        else:
            seeds = list(range(args.seed, args.seed + args.plants))
            rows = collect_rows(seeds, ["pipeline", "gt"], ("ideal", "stereo"), pipeline=sim_pipeline(),
                                foliage=("normal", "dense"), views_by_foliage=SURVEY_VIEWS,
                                progress=lambda k: print(f"  surveyed {k} / {len(seeds)}", flush=True) if k % 10 == 0 else None)
            path.write_text(json.dumps(rows))
        src = str(path.relative_to(HERE.parent))
    plants = sorted({r["plant"] for r in rows})
    cand = [r for r in rows if r["label"] == "ripe"]
    scored = [r for r in cand if r["features"]["clearance_m"] != NO_APPROACH]
    shipped = default_pick_model("extended")
    variants = [("shipped `pick_extended.json` (normal plants 1000..1059, stage-5 segmenter)",
                 shipped.predict_proba(shipped.matrix([r["features"] for r in scored])), scored)]
    normal = [r for r in scored if r["foliage"] == "normal"]
    variants.append(("fitted on normal rows (gate-passing), out of fold", out_of_fold_probabilities("extended", EXTENDED_FEATURES, normal), normal))
    variants.append(("fitted on normal + dense rows (gate-passing), out of fold",
                     out_of_fold_probabilities("extended", EXTENDED_FEATURES, scored), scored))
    p_all = out_of_fold_probabilities("extended", EXTENDED_FEATURES, cand)
    keep = [i for i, r in enumerate(cand) if r["features"]["clearance_m"] != NO_APPROACH]
    variants.append(("fitted on normal + dense candidates (as `p2ag train pick --foliage normal,dense`), out of fold",
                     p_all[keep], [cand[i] for i in keep]))
    table = ["| model | foliage | rows | should pick >= 0.5 | wrong pick >= 0.5 | other >= 0.5 | accuracy |", "|---|---|---|---|---|---|---|"]
    for name, p, sub in variants:
        for lv in ("normal", "dense"):
            idx = np.array([i for i, r in enumerate(sub) if r.get("foliage", "normal") == lv], int)
            if not len(idx):
                continue
            c = counts([sub[i] for i in idx], np.asarray(p)[idx])
            table.append(f"| {name} | {lv} | {c['rows']} | {c['pos'][0]} / {c['pos'][1]} | {c['wrong'][0]} / {c['wrong'][1]} | "
                         f"{c['other'][0]} / {c['other'][1]} | {c['acc']:.3f} |")
    _, _, rep = fit_models(rows, seed=args.seed)
    held = (f"`p2ag train pick`'s own split of these rows (75 / 25 % of the plants, seed {args.seed}): held-out accuracy paper "
            f"{rep['paper']['accuracy']:.3f}, extended {rep['extended']['accuracy']:.3f} (n = {rep['extended']['n']}), so its default "
            f"would be **{rep['default']}**; the shipped card's figures (normal plants, stage-5 segmenter): paper 0.651, extended 0.884 (n = 43).")
    print("\n".join(table))
    print(held)
    if args.no_write:
        return 0
    by = {lv: sum(1 for r in rows if r.get("foliage") == lv) for lv in ("normal", "dense")}
    body = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
            f"`benchmarks/bench_pick_foliage.py --rows {src}`: the rows of `p2ag train pick --plants {len(plants)} --seed {plants[0]} "
            "--perception pipeline,gt --depth ideal,stereo --foliage normal,dense` (TRAINING plants "
            f"{plants[0]}..{plants[-1]}, foliage levels in turns of four plants, {by['normal']} normal and {by['dense']} dense map "
            "fruit rows; dense plants looked at with the four views then NBV views, budget 8; the shipped stage-6 segmenter). "
            f"{len(cand)} candidates (labelled ripe), {len(scored)} past the pick gate: the rows counted here (the model scores "
            "only those). Cells: how many score >= 0.5 (the threshold). *should pick*: ripe, reachable, graspable, corridor "
            "clear by the truth (the label); *wrong pick*: no fruit, not ripe, or not graspable; *other*: ripe and graspable but "
            "blocked or out of reach by the truth (the loop's IK and corridor checks stop most of those).", "", *table, "", "- " + held]
    update_section(SECTION, "\n".join(body))
    return 0


if __name__ == "__main__":
    sys.exit(main())
