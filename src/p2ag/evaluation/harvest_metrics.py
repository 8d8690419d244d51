"""The harvest's measures, from trial records to the report: the loss reasons, the map's
precision and recall against the ground truth, and the harvest summary (``harvest`` of the report)."""

from __future__ import annotations

import math
from typing import Any, Iterable, Protocol, Sequence

import numpy as np

from p2ag.sim.oracle import (MapMatch, match_to_gt)
from p2ag.types import Fruit


#: Why a ripe reachable fruit was not picked, in the order of the pipeline (``harvest.losses``).
LOSS_REASONS = ("not_detected", "not_mapped", "labelled_not_ripe", "below_ripeness_gate", "too_little_support",
                "not_graspable", "rejected_by_pick_model", "no_clear_approach", "unreachable_plan",
                "dropped_at_confirming_look", "grasp_failed", "knocked_off", "loop_ended")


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


class TrialCounts(Protocol):
    """What :func:`harvest_summary` reads of a trial (:class:`p2ag.evaluation.trial.TrialRecord`)."""

    attempts: int
    successes: int
    picked_ripe_reachable: int
    wrong_picks: int
    ripe_left: int

    @property
    def ripe_reachable(self) -> int: ...
    @property
    def pickable_at_start(self) -> int: ...
    @property
    def knocked_off(self) -> int: ...
    @property
    def losses(self) -> dict[str, int]: ...
    @property
    def wrong_pick_counts(self) -> dict[str, int]: ...


def harvest_summary(trials: Sequence[TrialCounts]) -> dict[str, Any]:
    """Aggregate per-plant harvest trials (the ``harvest`` block of ``p2ag eval harvest``).

    ``success_rate`` is the share of the ripe reachable fruit (at the start) that were picked
    successfully (the issue's target); ``successes`` counts every successful pick, including ripe
    fruit the ground truth had not counted as reachable or graspable (those attempts are also
    ``wrong_picks``); ``success_per_attempt`` is successes per attempt.
    """
    att = sum(t.attempts for t in trials)
    suc = sum(t.successes for t in trials)
    rr = sum(t.ripe_reachable for t in trials)
    prr = sum(t.picked_ripe_reachable for t in trials)
    return {
        "pickable_at_start": sum(t.pickable_at_start for t in trials),
        "attempts": att,
        "successes": suc,
        "picked_ripe_reachable": prr,
        "success_rate": rate(prr, rr),
        "success_per_attempt": rate(suc, att),
        "wrong_picks": sum(t.wrong_picks for t in trials),
        "knocked_off": sum(t.knocked_off for t in trials),
        "ripe_left": sum(t.ripe_left for t in trials),
        "losses": {k: sum(t.losses.get(k, 0) for t in trials) for k in LOSS_REASONS},
        "wrong_pick_kinds": _sum_counts(t.wrong_pick_counts for t in trials),
    }


def _sum_counts(dicts: Iterable[dict[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for d in dicts:
        for k, v in d.items():
            out[k] = out.get(k, 0) + int(v)
    return dict(sorted(out.items()))


def median(values: Sequence[float]) -> float | None:
    return percentile(values, 50)

