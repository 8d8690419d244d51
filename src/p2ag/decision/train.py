"""``p2ag train pick``: fit the paper's and the extended pick model on simulated plants.

Labels come from the simulator: a fruit of the map should be picked when the true fruit it
stands for is ripe, within the arm's reach (IK) and not blocked for the gripper (the approach
corridor is clear of other fruit). With the classifier first (``ripe_gate``), only fruits the
map labels ripe are candidates, so the models are fitted on those rows. The plants are split
75/25 by plant; both models are scored on the held-out plants, the scores go into each model's
metadata, and :func:`p2ag.decision.pick.default_pick_model` picks the better one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from p2ag.decision.pick import EXTENDED_FEATURES, PAPER_FEATURES, PickModel, binary_metrics
from p2ag.errors import InputError


def collect_rows(seeds: Sequence[int], perception: Any, depth_modes: Sequence[str] = ("ideal", "stereo"),
                 progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    from p2ag.sim.harvest import HarvestConfig, survey_plant

    rows: list[dict[str, Any]] = []
    for k, s in enumerate(seeds):
        cfg = HarvestConfig(depth_mode=depth_modes[k % len(depth_modes)])
        out = survey_plant(int(s), perception, cfg)
        for r in out["rows"]:
            r["depth_mode"] = cfg.depth_mode
        rows.extend(out["rows"])
        if progress:
            progress(k + 1)
    return rows


def fit_models(rows: Sequence[dict[str, Any]], seed: int = 0, metadata: dict[str, Any] | None = None) -> tuple[PickModel, PickModel, dict[str, Any]]:
    cand = [r for r in rows if r["label"] == "ripe"]
    plants = sorted({r["plant"] for r in cand})
    if len(plants) < 4:
        raise InputError(f"pick training needs candidate fruit on at least 4 plants, got {len(plants)} (use more --plants)")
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
        m = PickModel.fit(name, feats, [r["features"] for r in train], [r["y"] for r in train])
        p_test = m.predict_proba(m.matrix([r["features"] for r in test])) if test else np.zeros(0)
        held = binary_metrics([r["y"] for r in test], (p_test >= m.threshold).astype(int))
        # refit on all candidate rows for the shipped model; keep the held-out score
        m = PickModel.fit(name, feats, [r["features"] for r in cand], [r["y"] for r in cand],
                          metadata={**(metadata or {}), "held_out": held, "training": report})
        models[name] = m
        report[name] = held
    best = max(models, key=lambda k: (report[k]["accuracy"] if report[k]["accuracy"] == report[k]["accuracy"] else -1, k == "extended"))
    report["default"] = best
    for m in models.values():
        m.metadata["default"] = best
    return models["paper"], models["extended"], report


def write_models(paper: PickModel, extended: PickModel, report: dict[str, Any], out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--out must be a folder", out_dir)
    p1, p2 = out_dir / "pick_paper.json", out_dir / "pick_extended.json"
    paper.save(p1)
    extended.save(p2)
    return [p1, p2]
