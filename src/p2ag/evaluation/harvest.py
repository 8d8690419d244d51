"""Harvest metrics: the map against the simulator's ground truth, the pick model, the harvest.

Pure functions over plain arrays and the simulator's :class:`~p2ag.sim.plant.PlantSpec`;
``evaluate_harvest`` (``p2ag eval harvest``) runs the simulated trials and aggregates them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from p2ag.types import Fruit


def gt_radius(radii_m: np.ndarray) -> float:
    """Radius of the sphere standing in for a (slightly flattened) ellipsoid: the mean semi-axis."""
    return float(np.mean(np.asarray(radii_m, float)))


@dataclass
class MapMatch:
    pairs: list[tuple[int, int, float]]  # (map index, gt index, centre distance m)
    unmatched_map: list[int]
    unmatched_gt: list[int]


def match_to_gt(est_centers: Sequence[np.ndarray], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
                gate_abs_m: float = 0.01) -> MapMatch:
    """One-to-one (Hungarian) matching of map fruits to true fruits; a pair counts when the
    estimated centre lies within the true radius + ``gate_abs_m`` of the true centre."""
    E = np.asarray(est_centers, float).reshape(-1, 3)
    G = np.asarray(gt_centers, float).reshape(-1, 3)
    if len(E) == 0 or len(G) == 0:
        return MapMatch([], list(range(len(E))), list(range(len(G))))
    D = np.linalg.norm(E[:, None, :] - G[None, :, :], axis=2)
    gate = np.asarray(gt_radii, float)[None, :] + gate_abs_m
    cost = np.where(D < gate, D, 1e6)
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(i), int(j), float(D[i, j])) for i, j in zip(rows, cols) if cost[i, j] < 1e6]
    mi = {p[0] for p in pairs}
    gi = {p[1] for p in pairs}
    return MapMatch(pairs, [i for i in range(len(E)) if i not in mi], [j for j in range(len(G)) if j not in gi])


def percentile(values: Sequence[float], q: float) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def rate(num: float, den: float) -> float | None:
    return float(num / den) if den else None


def map_metrics(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant map records ``{"n_map", "n_gt", "n_matched", "pos_err_m": [...],
    "radius_err_m": [...], "label_ok": [...]}`` into precision/recall/errors."""
    n_map = sum(r["n_map"] for r in records)
    n_gt = sum(r["n_gt"] for r in records)
    n_vis = sum(r.get("n_gt_visible", r["n_gt"]) for r in records)
    n_m = sum(r["n_matched"] for r in records)
    pos = [e for r in records for e in r["pos_err_m"]]
    rad = [e for r in records for e in r["radius_err_m"]]
    lab = [x for r in records for x in r["label_ok"]]
    return {
        "precision": rate(n_m, n_map),
        "recall": rate(n_m, n_gt),
        "recall_visible": rate(sum(r.get("n_matched_visible", r["n_matched"]) for r in records), n_vis),
        "position_error_mm_median": None if not pos else round(1000 * percentile(pos, 50), 2),
        "position_error_mm_p90": None if not pos else round(1000 * percentile(pos, 90), 2),
        "radius_error_mm_median": None if not rad else round(1000 * percentile(rad, 50), 2),
        "label_accuracy": rate(sum(lab), len(lab)),
        "n_map": n_map, "n_gt": n_gt, "n_gt_visible": n_vis, "n_matched": n_m,
    }


def map_record(fruits: Sequence[Fruit], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
               gt_labels: Sequence[str], gt_visible: Sequence[bool] | None = None) -> tuple[dict[str, Any], MapMatch]:
    m = match_to_gt([f.center_base_m for f in fruits], gt_centers, gt_radii)
    vis = list(gt_visible) if gt_visible is not None else [True] * len(gt_centers)
    rec = {
        "n_map": len(fruits), "n_gt": len(gt_centers), "n_gt_visible": int(sum(vis)), "n_matched": len(m.pairs),
        "n_matched_visible": int(sum(vis[j] for _, j, _ in m.pairs)),
        "pos_err_m": [d for _, _, d in m.pairs],
        "radius_err_m": [abs(fruits[i].radius_m - gt_radii[j]) for i, j, _ in m.pairs],
        "label_ok": [fruits[i].label == gt_labels[j] for i, j, _ in m.pairs],
    }
    return rec, m


def harvest_summary(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant harvest trials ``{"attempts", "successes", "wrong_picks", "ripe_left",
    "ripe_reachable", "knocked_off"}``.

    ``success_rate`` is successes per ripe reachable fruit (the share of the crop that was
    harvested, the issue's target); ``success_per_attempt`` is successes per attempt.
    """
    att = sum(t["attempts"] for t in trials)
    suc = sum(t["successes"] for t in trials)
    rr = sum(t["ripe_reachable"] for t in trials)
    return {
        "attempts": att,
        "successes": suc,
        "success_rate": rate(suc, rr),
        "success_per_attempt": rate(suc, att),
        "wrong_picks": sum(t["wrong_picks"] for t in trials),
        "knocked_off": sum(t.get("knocked_off", 0) for t in trials),
        "ripe_left": sum(t["ripe_left"] for t in trials),
    }


def _median(values: Sequence[float]) -> float | None:
    return percentile(values, 50)


def evaluate_harvest(plants: int, seed: int, depth_mode: str = "ideal", perception: str = "pipeline",
                     model_kind: str | None = None, baseline: bool = True, progress: Any | None = None,
                     model_path: Any | None = None) -> dict[str, Any]:
    """``p2ag eval harvest``: harvest ``plants`` simulated plants (seeds ``seed`` ..) with the map
    and, unless ``baseline`` is False, with the direct baseline; the report of the issue."""
    import time as _time

    from p2ag.decision.pick import PickModel, binary_metrics, default_pick_model
    from p2ag.sim.harvest import HarvestConfig, Perception, harvest_plant

    model = PickModel.load(model_path) if model_path is not None else default_pick_model(model_kind)
    perc = Perception(perception)
    cfg = HarvestConfig(depth_mode=depth_mode)
    t0 = _time.perf_counter()
    trials, base_trials = [], []
    for k in range(plants):
        s = seed + k
        trials.append(harvest_plant(s, model, perc, cfg, mode="map"))
        if baseline:
            base_trials.append(harvest_plant(s, model, perc, cfg, mode="direct"))
        if progress is not None:
            progress(k + 1)
    rows = [r for t in trials for r in t["pick_rows"]]
    y = [r["y"] for r in rows]
    yp = [int(r["p"] >= model.threshold) for r in rows]
    pm = binary_metrics(y, yp)
    cycles = [c for t in trials for c in t["cycles"]]
    report: dict[str, Any] = {
        "plants": plants,
        "seed": seed,
        "depth": depth_mode,
        "perception": perc.description,
        "pick_model_name": model.name,
        "fruits_gt": sum(t["n_fruits"] for t in trials),
        "ripe_reachable": sum(t["ripe_reachable"] for t in trials),
        "map": map_metrics([t["map"] for t in trials]),
        "pick_model": {"accuracy": pm["accuracy"], "precision": pm["precision"], "recall": pm["recall"], "n": pm["n"],
                       "positives": int(sum(y))},
        "harvest": harvest_summary(trials),
        "cycle_s": {
            "perception_median": _median([c["perception_s"] + c["decision_s"] for c in cycles if c["n_map"] or True]),
            "total_median": _median([c["total_s"] for c in cycles]),
            "cycles": len(cycles),
        },
        "wall_s": round(_time.perf_counter() - t0, 1),
        "per_plant": [{k: t[k] for k in ("plant_seed", "n_fruits", "ripe_reachable", "attempts", "successes", "wrong_picks",
                                         "knocked_off", "ripe_left")} for t in trials],
    }
    if baseline:
        report["baseline_direct"] = harvest_summary(base_trials)
        report["baseline_direct"]["per_plant"] = [{k: t[k] for k in ("plant_seed", "attempts", "successes", "wrong_picks", "knocked_off", "ripe_left")}
                                                  for t in base_trials]
    return report
