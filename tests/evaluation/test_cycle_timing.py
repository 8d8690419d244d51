"""``p2ag bench`` (p2ag.evaluation.cycle_timing): the cycle timed per stage, with a planning source too."""

from __future__ import annotations

import json

import pytest


def test_bench_with_next_best_views_reports_the_planning(tmp_path):
    pytest.importorskip("mujoco")
    from p2ag.cli import main

    out = tmp_path / "bench.json"
    main(["bench", "--plants", "1", "--repeats", "1", "--seed", "2200", "--foliage", "dense", "--viewpoints", "nbv",
          "--max-views", "5", "--out", str(out)])
    rep = json.loads(out.read_text())
    assert rep["viewpoints"] == "nbv" and rep["max_views"] == 5
    assert rep["views_per_cycle_median"] == 5  # this dense plant (a tuning seed of the planner) gets a planned view
    assert rep["cycle_ms_median"] > 0 and set(rep["stage_ms_median"]) >= {"segmentation", "fusion", "decision"}
    assert rep["planning_cpu_ms_per_planned_view_median"] > 0
    assert rep["planning_cpu_ms_per_look_median"] >= 0
