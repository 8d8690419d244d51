"""Fitting the paper's and the extended pick model on labelled rows (``p2ag train pick``; the
rows come from simulated plants, :mod:`p2ag.sim.survey`).

Labels come from the simulator: a fruit of the map should be picked when the true fruit it
stands for is ripe, within the arm's reach (IK) and not blocked for the gripper (the approach
corridor is clear of other fruit). With the classifier first (``ripe_gate``), only fruits the
map labels ripe are candidates, so the models are fitted on those rows. The plants are split
75/25 by plant; both models are scored on the held-out plants, the scores go into each model's
metadata, and :func:`p2ag.decision.pick.default_pick_model` picks the better one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from p2ag.decision.pick import EXTENDED_FEATURES, PAPER_FEATURES, PickModel, binary_metrics
from p2ag.errors import InputError


SHIPPED_THRESHOLD = 0.5


def is_wrong_pick(row: dict[str, Any]) -> bool:
    """An attempt on this row's fruit would be a wrong pick that the arm cannot catch by itself:
    the map fruit stands for no true fruit, for one that is not ripe, or for one the gripper cannot
    hold. (Reach is left out: the loop asks the arm's IK before every attempt and re-decides.) Rows
    without these fields fall back to ``ripe_reachable``, then to the label."""
    if "gt_cls" in row:
        return row.get("gt_id") is None or row["gt_cls"] != "ripe" or not row.get("graspable", True)
    return not bool(row.get("ripe_reachable", row["y"]))


def out_of_fold_probabilities(name: str, features: Sequence[str], rows: Sequence[dict[str, Any]], folds: int = 4,
                              seed: int = 0) -> np.ndarray:
    """Each row's pick probability from a model fitted without its plant (``folds`` folds by plant)."""
    plants = sorted({r["plant"] for r in rows})
    order = np.random.default_rng(seed + 1).permutation(len(plants))
    fold_of = {plants[i]: k % folds for k, i in enumerate(order)}
    p = np.full(len(rows), np.nan)
    for k in range(folds):
        train = [r for r in rows if fold_of[r["plant"]] != k]
        idx = [i for i, r in enumerate(rows) if fold_of[r["plant"]] == k]
        if not idx or len({r["y"] for r in train}) < 2:
            continue
        m = PickModel.fit(name, features, [r["features"] for r in train], [r["y"] for r in train])
        p[idx] = m.predict_proba(m.matrix([rows[i]["features"] for i in idx]))
    return p


def threshold_for_zero_wrong_picks(p: np.ndarray, y: Sequence[int], wrong: Sequence[bool], floor: float = 0.2,
                                   ceiling: float = 0.9, margin: float = 0.02) -> tuple[float, dict[str, Any]]:
    """The lowest threshold in [floor, ceiling] above every wrong-pick row's probability (plus a
    margin), and the recall of the "should pick" rows it keeps."""
    p = np.asarray(p, float)
    ok = np.isfinite(p)
    y = np.asarray(y, int)[ok]
    wrong = np.asarray(wrong, bool)[ok]
    p = p[ok]
    worst = float(p[wrong].max()) if wrong.any() else 0.0
    thr = float(np.clip(worst + margin, floor, ceiling))
    pos = y == 1
    return round(thr, 3), {"value": round(thr, 3), "rule": "lowest above every wrong-pick row's out-of-fold probability (+0.02), in [0.2, 0.9]",
                           "max_wrong_pick_p": round(worst, 3), "rows": int(ok.sum()), "wrong_pick_rows": int(wrong.sum()),
                           "recall": None if not pos.any() else round(float((p[pos] >= thr).mean()), 3),
                           "recall_at_0.5": None if not pos.any() else round(float((p[pos] >= 0.5).mean()), 3)}


def fit_models(rows: Sequence[dict[str, Any]], seed: int = 0, metadata: dict[str, Any] | None = None) -> tuple[PickModel, PickModel, dict[str, Any]]:
    cand = [r for r in rows if r["label"] == "ripe"]
    plants = sorted({r["plant"] for r in cand})
    if len(plants) < 4:
        raise InputError(f"pick training needs candidate fruit on at least 4 plants, got {len(plants)} (use more `plants`)", mentions=("plants",))
    rng = np.random.default_rng(seed)
    rng.shuffle(plants)
    n_test = max(1, len(plants) // 4)
    test_p = set(plants[:n_test])
    train = [r for r in cand if r["plant"] not in test_p]
    test = [r for r in cand if r["plant"] in test_p]
    report: dict[str, Any] = {"rows": len(rows), "candidates": len(cand), "train_rows": len(train), "test_rows": len(test),
                              "train_positive": int(sum(r["y"] for r in train)), "test_positive": int(sum(r["y"] for r in test)),
                              "plants": len({r["plant"] for r in rows})}
    models = {}
    for name, feats in (("paper", PAPER_FEATURES), ("extended", EXTENDED_FEATURES)):
        # what a threshold that lets no wrong pick through would cost, on out-of-fold probabilities
        # (reported; the shipped threshold stays 0.5, see the model card)
        p_oof = out_of_fold_probabilities(name, feats, cand, seed=seed)
        _, thr_report = threshold_for_zero_wrong_picks(p_oof, [r["y"] for r in cand], [is_wrong_pick(r) for r in cand])
        thr = SHIPPED_THRESHOLD
        m = PickModel.fit(name, feats, [r["features"] for r in train], [r["y"] for r in train], threshold=thr)
        p_test = m.predict_proba(m.matrix([r["features"] for r in test])) if test else np.zeros(0)
        held = binary_metrics([r["y"] for r in test], (p_test >= m.threshold).astype(int))
        # refit on all candidate rows for the shipped model; keep the held-out score
        m = PickModel.fit(name, feats, [r["features"] for r in cand], [r["y"] for r in cand], threshold=thr,
                          metadata={**(metadata or {}), "held_out": held, "training": report, "threshold": thr_report})
        models[name] = m
        report[name] = held
        report[f"{name}_threshold"] = thr_report
    best = max(models, key=lambda k: (report[k]["accuracy"] if report[k]["accuracy"] is not None else -1.0, k == "extended"))
    report["default"] = best
    for m in models.values():
        m.metadata["default"] = best
    return models["paper"], models["extended"], report


def write_models(paper: PickModel, extended: PickModel, report: dict[str, Any], out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("must be a folder", out_dir, option="out_dir")
    p1, p2 = out_dir / "pick_paper.json", out_dir / "pick_extended.json"
    paper.save(p1)
    extended.save(p2)
    return [p1, p2]


def model_card(report: dict[str, Any], perception: str, seeds: Sequence[int], depth_modes: Sequence[str],
               n_perceptions: int = 1, foliage: Sequence[str] = ("normal",),
               survey_views: dict[str, tuple[str, int | None]] | None = None) -> str:
    def fmt(m: dict[str, Any]) -> str:
        f = lambda v: "n/a" if v is None or v != v else f"{v:.3f}"  # noqa: E731
        return f"accuracy {f(m['accuracy'])}, precision {f(m['precision'])}, recall {f(m['recall'])} (n = {m['n']})"

    turns = " (taking turns across plants, a full round of depth modes each)" if n_perceptions > 1 else ""
    views = survey_views or {}

    def look(level: str) -> str:
        kind, n = views.get(level, ("quarter-sphere", None))
        return "the four quarter-sphere views" if kind == "quarter-sphere" else f"the four views, then {kind} views (budget {n})"

    levels = list(foliage)
    if len(levels) > 1:
        per = "; ".join(f"{lv}: {look(lv)}" for lv in levels)
        plants_text = (f"foliage levels {', '.join(levels)} taking turns after a full round of perceptions and depth modes each "
                       f"(`--foliage {','.join(levels)}`). One look per plant ({per})")
    else:
        plants_text = f"foliage {levels[0]}. One look per plant ({look(levels[0])})"
    return f"""# Pick models: `pick_paper.json`, `pick_extended.json`

Logistic regression (scikit-learn, balanced class weights, standardised features), stored as a
small JSON file (`format: p2ag-pick-model/1`: feature names, coefficients, intercept, mean,
scale, threshold), loaded and validated by `p2ag.decision.pick.PickModel.load`.

- **paper**: exactly the paper's parameters: depth (m, camera of the fruit's reference view:
  `centre` when it saw the fruit, else the view with the largest mask), width in the base frame
  (m), segmentation area (px).
- **extended**: the paper's three plus what the semantic map knows: fused probability of
  `ripe`, fitted radius, visibility (seen area over a full disc's), clearance of the best
  approach corridor to other fruit, margin to the arm's reach limit, and the smallest of these
  margins and of the radius's margin to what the gripper holds (`margin_m`).

As in the paper the classifier comes first: only fruits the map labels `ripe` are candidates
(`ripe_gate`), so both models are fitted on those rows. Probabilities below the model's
`threshold` (0.5) mean "no pick". A threshold chosen for zero wrong picks was measured and not
shipped: the lowest one above the out-of-fold probability (4 folds by plant) of every candidate that
would be a wrong pick the arm cannot catch by itself (a map fruit standing for no fruit, for one not
ripe, or for one the gripper cannot hold; reach is left to the arm's IK before each attempt), plus
0.02, within [0.2, 0.9], would be

- paper: {report['paper_threshold']['value']} (highest wrong-pick probability {report['paper_threshold']['max_wrong_pick_p']},
  {report['paper_threshold']['wrong_pick_rows']} wrong-pick rows of {report['paper_threshold']['rows']}), keeping {report['paper_threshold']['recall']}
  of the fruit to pick against {report['paper_threshold']['recall_at_0.5']} at 0.5;
- extended: {report['extended_threshold']['value']} (highest wrong-pick probability {report['extended_threshold']['max_wrong_pick_p']},
  {report['extended_threshold']['wrong_pick_rows']} wrong-pick rows), keeping {report['extended_threshold']['recall']} against {report['extended_threshold']['recall_at_0.5']} at 0.5.

The wrong-pick rows are mostly half-ripe fruit that the classifier calls ripe with high confidence
(their colours overlap the ripe ones in the simulator, as on Laboro photos): no threshold on the
pick model separates them, and in the harvest (20 tuning plants, docs/RESULTS.md) a 0.9 threshold
picked 7 of 20 ripe reachable fruit against 14 at 0.5, for 2 wrong picks against 3. `p2ag eval
harvest --pick-threshold` measures any other value.

A fruit whose best approach is blocked by other fruit is not attempted at all (the harvest loop's
map policy waits until its neighbours are picked).

## Training data

`p2ag train pick` on {len(seeds)} simulated plants (seeds {min(seeds)}..{max(seeds)}, disjoint from the
evaluation seeds 0..), depth modes {', '.join(depth_modes)} alternating, perception: {perception}{turns};
{plants_text}; each map fruit is matched to the true fruit it stands for. Label 1
("should pick") when that fruit is ripe, reachable (IK for the pre-grasp and grasp poses of its
best true approach) and graspable, and its approach corridor is clear of the other fruit; map
fruits matching no true fruit get 0. Rows: {report['rows']}, candidates (labelled ripe): {report['candidates']},
train {report['train_rows']} ({report['train_positive']} positive), held-out {report['test_rows']} ({report['test_positive']} positive; 25 % of the plants).

## Held-out scores (candidates on held-out plants)

- paper: {fmt(report['paper'])}
- extended: {fmt(report['extended'])}

Default (`p2ag.decision.pick.default_pick_model()`): **{report['default']}** (the better held-out
accuracy). The shipped files were then refitted on all candidate rows. Small held-out sets make
these numbers noisy; `p2ag eval harvest` reports the pick model on fresh plants.

## Limits

Simulated plants only (the project's procedural greenhouse); "blocked" means blocked by other
fruit (leaves and stems do not collide in the simulator). No real-robot data.
"""
