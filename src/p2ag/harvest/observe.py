"""One look at the plant: the camera visits the viewpoints, the per-view perception measures
every fruit, and the semantic map fuses the observations.

:func:`observe_views` is the one place that does this, for the harvest loop, ``p2ag plan``,
``p2ag bench`` and the demo.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol, Sequence

from p2ag.harvest.robot import Robot
from p2ag.mapping.semantic_map import MapConfig, SemanticMap
from p2ag.mapping.viewpoints import Viewpoint, axes_meeting_point
from p2ag.pipeline import FrameResult
from p2ag.types import Frame, FruitObservation, Instances


class Perception(Protocol):
    """The per-view perception: :class:`p2ag.pipeline.Pipeline` or any object with the same
    ``process(frame, view) -> FrameResult`` and a ``description`` in words."""

    description: str

    def process(self, frame: Frame, view: str | None = None) -> FrameResult: ...


@dataclass
class ViewCapture:
    """One view of a look: the frame as captured and what the perception found in it."""

    name: str
    frame: Frame
    instances: Instances
    observations: list[FruitObservation]
    timings_s: dict[str, float] = field(default_factory=dict)
    reached: bool = True  # the camera got to the requested pose (else: its best attempt)


@dataclass
class Look:
    """The views of one look and the semantic map built from them."""

    captures: list[ViewCapture]
    semantic_map: SemanticMap
    perception_s: float  # perception + fusion (the robot's compute)
    capture_s: float  # moving and capturing (rendering in simulation)
    planning_s: float = 0.0  # choosing the viewpoints (a next-best-view source; 0 for fixed views)
    planned_views: int = 0  # views a planner chose after its initial ones
    planning_cpu_s: float = 0.0  # the same in CPU time of the planning thread (fairer on a shared machine)
    #: targeted looks at fruit the map was unsure of (p2ag.harvest.inspect.Inspection), after the views above;
    #: their views are in ``semantic_map``, not in ``captures``
    inspections: list = field(default_factory=list)


def capture_view(robot: Robot, perception: Perception, vp: Viewpoint, smap: SemanticMap) -> tuple[ViewCapture, float, float]:
    """Move to ``vp``, capture, perceive, add to ``smap``: ``(capture, capture_s, perception_s)``."""
    t0 = time.perf_counter()
    reached = robot.move_camera(vp.T_base_cam)
    frame = robot.capture()
    t1 = time.perf_counter()
    result = perception.process(frame, view=vp.name)
    t2 = time.perf_counter()
    smap.add(vp.name, result.observations, T_base_cam=frame.T_base_cam, camera=frame.camera)
    t3 = time.perf_counter()
    timings = {**result.timings_s, "fusion_add": t3 - t2}
    return ViewCapture(vp.name, frame, result.instances, result.observations, timings, bool(reached)), t1 - t0, t3 - t1


def finish_look(captures: list[ViewCapture], smap: SemanticMap, perception_s: float, capture_s: float) -> Look:
    """The map's final fusion (timed into the last capture's ``fusion``) and the :class:`Look`."""
    t0 = time.perf_counter()
    smap.fruits()
    fusion = time.perf_counter() - t0
    if captures:
        captures[-1].timings_s["fusion"] = fusion
    return Look(captures, smap, perception_s + fusion, capture_s)


def observe_views(robot: Robot, perception: Perception, viewpoints: Sequence[Viewpoint], seed: int = 0) -> Look:
    """Move the camera to each viewpoint in turn, capture, perceive, and add to a fresh map.

    Every stage's time goes into the capture's ``timings_s`` (segmentation, classification,
    measurement, ``fusion_add``); ``Look.perception_s`` adds the map's final fusion.
    """
    # the plant's region: around the point where the views' optical axes meet
    centre = axes_meeting_point([vp.T_base_cam for vp in viewpoints])
    smap = SemanticMap(MapConfig(roi_center_m=None if centre is None else tuple(float(x) for x in centre)), seed=int(seed))
    captures: list[ViewCapture] = []
    perception_s = capture_s = 0.0
    for vp in viewpoints:
        cap, dc, dp = capture_view(robot, perception, vp, smap)
        captures.append(cap)
        capture_s += dc
        perception_s += dp
    return finish_look(captures, smap, perception_s, capture_s)
