"""The robot as the harvest loop sees it: any arm with a camera on it, simulated, replayed or real."""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from p2ag.decision.grasp import GraspConfig
from p2ag.harvest.records import PickReport
from p2ag.types import Frame, HarvestPlan

__all__ = ["Robot", "PickReport"]


@runtime_checkable
class Robot(Protocol):
    """What :class:`~p2ag.harvest.loop.HarvestLoop` needs of a robot.

    - ``grasp_config``: the arm's reach limits and gripper geometry, for the grasp planner;
    - ``move_camera(T_base_cam)``: move the camera to the pose (OpenCV optical frame in the base
      frame); True when it got there, False when it stopped at its best attempt (the pose of the
      next capture says where it is);
    - ``capture()``: a :class:`~p2ag.types.Frame` (rgb, depth, camera, ``T_base_cam`` as measured);
    - ``can_reach(poses)``: whether the tool can reach each ``T_base_tool`` of ``poses`` in turn
      (the pre-grasp, then the grasp), moving in a straight line from one to the next (a linear
      move: the approach must not swing the tool through the plant);
    - ``execute(plan)``: carry out a :class:`~p2ag.types.HarvestPlan`, report what happened.
    """

    grasp_config: GraspConfig

    def move_camera(self, T_base_cam: np.ndarray) -> bool: ...

    def capture(self) -> Frame: ...

    def can_reach(self, poses: Sequence[np.ndarray]) -> bool: ...

    def execute(self, plan: HarvestPlan) -> PickReport: ...
