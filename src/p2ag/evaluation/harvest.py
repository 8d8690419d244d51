"""Harvest evaluation over many simulated plants (``p2ag eval harvest``).

:func:`evaluate_harvest` runs :func:`~p2ag.evaluation.trial.run_trial` over many plants, with the
map and with the direct baseline, and aggregates map, pick-model and harvest metrics
(:mod:`p2ag.evaluation.harvest_metrics`). The cycle timing of ``p2ag bench`` is in
:mod:`p2ag.evaluation.cycle_timing`.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Sequence

from p2ag.decision.pick import PickModel, binary_metrics, resolve_pick_model
from p2ag.evaluation.harvest_metrics import median, harvest_summary, map_metrics
from p2ag.evaluation.trial import run_trial
from p2ag.evaluation.visibility import visibility_blocks
from p2ag.harvest.records import CycleRecord
from p2ag.sim.config import HarvestConfig, sim_pipeline
from p2ag.sim.perception import perception_description


def targeted_summary(cycles: Sequence[CycleRecord]) -> dict[str, Any]:
    """The targeted looks of every cycle (``targeted`` of the report): how many, how many found a
    clear reachable pose, how many left the fruit pickable by the gate, and the confirming looks
    taken again from a clear pose."""
    looks = [i for c in cycles for i in c.inspected]
    return {"looks": len(looks), "posed": sum(i["view"] is not None for i in looks), "helped": sum(bool(i.get("helped")) for i in looks),
            "per_cycle_mean": round(len(looks) / len(cycles), 3) if cycles else None,
            "confirm_second_looks": sum(bool(c.confirm and c.confirm.get("second_look")) for c in cycles)}


def evaluate_harvest(plants: int, seed: int, depth_mode: str = "ideal", perception: str = "pipeline",
                     pick_model: str | PickModel | None = None, baseline: bool = True,
                     progress: Any | None = None, classifier: Path | None = None,
                     threshold: float | None = None, foliage: str = "normal", viewpoints: str = "quarter-sphere",
                     max_views: int | None = None, targeted_looks: bool = True,
                     config_overrides: dict[str, Any] | None = None, model_path: Path | None = None) -> dict[str, Any]:
    """``p2ag eval harvest``: harvest ``plants`` simulated plants (seeds ``seed`` ..) with the map
    and, unless ``baseline`` is False, with the direct baseline; the report of the issue.
    ``config_overrides``: other :class:`HarvestConfig` fields (benchmarks' controls), e.g.
    ``{"confirm_min_refine_radius_share": 0.0}``; ``model_path``: the pipeline's YOLACT model instead of the
    shipped default (``--model``; the report's ``segmenter_model``)."""
    model = pick_model if isinstance(pick_model, PickModel) else resolve_pick_model(pick_model)
    pipe = sim_pipeline(classifier=classifier, model_path=model_path) if perception == "pipeline" else None
    cfg = HarvestConfig(depth_mode=depth_mode, threshold=threshold, foliage=foliage, viewpoints=viewpoints, max_views=max_views,
                        targeted_looks=targeted_looks)
    if config_overrides:
        cfg = dataclasses.replace(cfg, **config_overrides)
    t0 = time.perf_counter()
    trials, base_trials = [], []
    for k in range(plants):
        s = seed + k
        trials.append(run_trial(s, model, perception, cfg, mode="map", pipeline=pipe))
        if baseline:
            base_trials.append(run_trial(s, model, perception, cfg, mode="direct", pipeline=pipe))
        if progress is not None:
            progress(k + 1)
    rows = [r for t in trials for r in t.pick_rows]
    y = [r["y"] for r in rows]
    thr = model.threshold if threshold is None else float(threshold)
    yp = [int(r["p"] >= thr) for r in rows]
    pm = binary_metrics(y, yp)
    cand = [(r["y"], int(r["p"] >= thr)) for r in rows if r["label"] == "ripe"]
    pc = binary_metrics([a for a, _ in cand], [b for _, b in cand])
    cycles = [c for t in trials for c in t.cycles]
    report: dict[str, Any] = {
        "plants": plants,
        "seed": seed,
        "depth": depth_mode,
        "foliage": foliage,
        "viewpoints": viewpoints,
        "max_views": max_views,
        "targeted_looks": targeted_looks,
        "perception": perception_description(perception, pipe),
        "segmenter_model": None if model_path is None else str(model_path),
        "pick_model_name": model.name,
        "pick_threshold": thr,
        "fruits_gt": sum(t.n_fruits for t in trials),
        "ripe_reachable": sum(t.ripe_reachable for t in trials),
        "map": map_metrics([t.map for t in trials if t.map is not None]),
        "pick_model": {"accuracy": pm["accuracy"], "precision": pm["precision"], "recall": pm["recall"], "n": pm["n"],
                       "positives": int(sum(y)),
                       "candidates": {"n": pc["n"], "accuracy": pc["accuracy"], "precision": pc["precision"], "recall": pc["recall"]}},
        "harvest": harvest_summary(trials),
        **visibility_blocks([t.first_look for t in trials], [t.planning for t in trials]),
        "targeted": targeted_summary(cycles),
        "cycle_s": {
            "perception_median": median([c.perception_s + c.decision_s for c in cycles]),
            "total_median": median([c.total_s for c in cycles]),
            "cycles": len(cycles),
        },
        "wall_s": round(time.perf_counter() - t0, 1),
        "per_plant": [t.per_plant_json(("plant_seed", "n_fruits", "ripe_reachable", "attempts", "successes", "picked_ripe_reachable",
                                        "wrong_picks", "knocked_off", "ripe_left", "losses")) for t in trials],
    }
    if baseline:
        report["baseline_direct"] = harvest_summary(base_trials)
        report["baseline_direct"]["per_plant"] = [t.per_plant_json(("plant_seed", "attempts", "successes", "picked_ripe_reachable",
                                                                     "wrong_picks", "knocked_off", "ripe_left", "losses"))
                                                  for t in base_trials]
    return report

