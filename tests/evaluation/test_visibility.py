"""Per-fruit visibility summaries (the ``visibility`` and ``detection`` blocks of eval harvest)."""

from __future__ import annotations

import math

import numpy as np

from p2ag.evaluation.visibility import detection_summary, silhouette_px, visibility_blocks, visibility_summary
from p2ag.mapping.viewpoints import look_from
from p2ag.types import CameraIntrinsics


def test_histogram_shares_and_mean_fraction():
    s = visibility_summary([(0, 0.0), (1, 0.2), (2, 0.5), (3, 0.6), (5, 0.7)])
    assert s["views_histogram"] == {"0": 0.2, "1": 0.2, "2": 0.2, "3+": 0.4}
    assert math.isclose(s["mean_visible_fraction"], 0.4) and s["n"] == 5
    assert visibility_summary([])["views_histogram"]["0"] is None
    assert detection_summary(3, 4) == {"ripe_reachable_detected": 3, "ripe_reachable": 4, "rate": 0.75}


def test_silhouette_of_a_sphere_ahead_and_behind():
    cam = CameraIntrinsics.from_fov(640, 480, math.radians(58.0))
    T = look_from(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    n = silhouette_px(np.array([0.5, 0.0, 0.0]), 0.03, T, cam)
    r_px = cam.fx * 0.03 / math.sqrt(0.5**2 - 0.03**2)
    assert abs(n - math.pi * r_px**2) < 0.05 * math.pi * r_px**2
    assert silhouette_px(np.array([-0.5, 0.0, 0.0]), 0.03, T, cam) == 0
    assert silhouette_px(np.array([0.5, 0.0, 0.6]), 0.03, T, cam) == 0  # outside the image


def test_blocks_from_first_look_records():
    recs = [{"views": ["a", "b", "c", "d", "e"], "planning_s": 0.1, "planned_views": 1, "planning_cpu_s": 0.05,
             "fruit": [{"id": 1, "views_seen": 0, "visible_fraction": 0.0, "detected": False},
                       {"id": 2, "views_seen": 3, "visible_fraction": 0.5, "detected": True}]}, None]
    b = visibility_blocks(recs)
    assert b["visibility"]["views_histogram"]["0"] == 0.5 and b["detection"]["rate"] == 0.5
    assert b["views"]["per_look_mean"] == 5 and b["views"]["planning_s_per_planned_view_median"] == 0.1
