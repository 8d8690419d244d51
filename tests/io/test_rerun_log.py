"""rerun recordings: written to a file only (no viewer), with the entities the module documents."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.io.rerun_log import RerunRecording, log_fruits, log_plan, log_view
from p2ag.synthetic import example_scene
from p2ag.types import Fruit, FruitObservation, HarvestPlan


def test_recording_holds_view_map_and_plan(tmp_path):
    frame, _, _ = example_scene(0, 96, 72)
    obs = FruitObservation(id=0, view="v", bbox_xyxy=np.array([10, 10, 30, 30.0]), score=0.9, area_px=300.0,
                           centroid_px=np.array([20.0, 20.0]), xyz_camera_m=np.array([0.0, 0.0, 0.5]), width_m=0.05, label="ripe",
                           label_probs={"ripe": 0.9, "half_ripe": 0.1, "unripe": 0.0, "rotten": 0.0})
    fruits = [Fruit(id=1, center_base_m=np.array([0.5, 0.0, 0.8]), radius_m=0.03, label="ripe", label_probs={"ripe": 0.8},
                    pick_probability=0.7)]
    T = np.eye(4)
    T[:3, 3] = (0.4, 0.0, 0.8)
    plan = HarvestPlan(fruit_id=1, probability=0.7, T_base_pregrasp=T, T_base_grasp=T @ np.diag([1, 1, 1, 1.0]))
    path = tmp_path / "cycle.rrd"
    with RerunRecording(path) as rec:
        log_view(rec.rec, frame, [obs], entity="world/views/left")
        log_fruits(rec.rec, fruits)
        log_plan(rec.rec, plan)
        log_plan(rec.rec, HarvestPlan(fruit_id=None, probability=0.0))
    blob = path.read_bytes()
    assert blob[:4] == b"RRF2"
    for entity in (b"world/views/left/image", b"world/views/left/points", b"world/map/fruits", b"world/plan/grasp", b"world/plan/pregrasp"):
        assert entity in blob, entity
    assert [p.name for p in tmp_path.iterdir()] == ["cycle.rrd"]


def test_failed_recording_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with RerunRecording(tmp_path / "x.rrd"):
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="must end in .rrd"):
        RerunRecording(tmp_path / "x.txt")
