"""Evaluation-only perception of the simulated robot: :class:`GroundTruthPerception` (the
renderer's instance masks and the plant's true labels), and :func:`make_perception`, which picks it
or the pipeline."""

from __future__ import annotations

import time

import numpy as np

from p2ag import LABELS
from p2ag.choices import PERCEPTIONS
from p2ag.errors import InputError
from p2ag.geometry.measure import measure
from p2ag.harvest.observe import Perception
from p2ag.pipeline import FrameResult, Pipeline
from p2ag.sim.config import sim_pipeline
from p2ag.sim.robot import SimRobot
from p2ag.types import Frame, Instances

def gt_instances(instance_ids: np.ndarray, min_area: int, exclude: set[int] = frozenset()) -> tuple[Instances, np.ndarray]:
    ids = [int(i) for i in np.unique(instance_ids) if i != 0 and int(i) not in exclude]
    masks, keep = [], []
    for i in ids:
        m = instance_ids == i
        if m.sum() >= min_area:
            masks.append(m)
            keep.append(i)
    h, w = instance_ids.shape
    if not masks:
        return Instances.empty(h, w), np.zeros(0, np.int64)
    return Instances.from_masks(np.stack(masks)), np.array(keep, np.int64)


class GroundTruthPerception:
    """Evaluation-only perception: the renderer's instance masks and the plant's true labels,
    measured like the pipeline's (isolates mapping and decision errors from perception errors)."""

    description = "gt (renderer masks, true labels)"

    def __init__(self, robot: SimRobot, min_area_px: int | None = None):
        self.robot = robot
        self.min_area_px = robot.cfg.min_gt_area_px if min_area_px is None else int(min_area_px)

    def process(self, frame: Frame, view: str | None = None) -> FrameResult:
        rr = self.robot.render_of(frame)
        t0 = time.perf_counter()
        inst, ids = gt_instances(rr.instance_ids, self.min_area_px, self.robot.removed)
        t1 = time.perf_counter()
        obs = measure(inst, frame.depth_m, frame.camera, frame.T_base_cam, view=view or frame.name, keep_masks=False)
        plant = self.robot.world.plant
        for o in obs:
            cls = plant.fruit(int(ids[o.id])).cls
            o.label = cls
            o.label_probs = {k: float(k == cls) for k in LABELS}
        t2 = time.perf_counter()
        return FrameResult(frame, inst, obs, {"segmentation": t1 - t0, "classification": 0.0, "measurement": t2 - t1})


def make_perception(kind: str, robot: SimRobot, pipeline: Pipeline | None = None) -> Perception:
    """The simulated robot's perception: ``pipeline`` (``pipeline``, or :func:`sim_pipeline`) or
    ``gt`` (the renderer's masks and true labels, :class:`GroundTruthPerception`)."""
    if kind == "gt":
        return GroundTruthPerception(robot)
    if kind == "pipeline":
        return pipeline if pipeline is not None else sim_pipeline()
    raise InputError(f"perception must be one of {', '.join(PERCEPTIONS)}, got {kind!r}")


def perception_description(kind: str, pipeline: Pipeline | None = None) -> str:
    """In words, for reports: the ground-truth perception, or the given pipeline's stages."""
    if kind == "gt":
        return GroundTruthPerception.description
    if pipeline is None:
        raise ValueError("the pipeline perception needs its pipeline to be described")
    return pipeline.description
