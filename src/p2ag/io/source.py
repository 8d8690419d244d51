"""The frame source: what every input of ``p2ag run``, ``plan`` and ``batch`` looks like to the pipeline.

Implemented by :class:`p2ag.io.frames.FrameFolder` (a frame folder) and
:class:`p2ag.io.rosbag.BagFrames` (a ROS 1 / ROS 2 bag); a RealSense recording or a live camera
would be one more. The pipeline never sees where a frame came from.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from p2ag.jsontypes import JsonObject
from p2ag.types import CameraIntrinsics, Frame


@runtime_checkable
class FrameSource(Protocol):
    """A checked recording of frames with names.

    - ``names``: the frames in order (output files are ``NAME.json``, ``NAME_overlay.png``);
    - ``camera``: the colour camera's intrinsics; ``poses``: ``T_base_cam`` by name where known;
      ``has_depth``: whether frames carry depth;
    - :meth:`check_all` reads every frame once, so that a bad one fails before anything is written;
    - :meth:`load` reads one :class:`~p2ag.types.Frame`;
    - :meth:`notes`: what a run says once about the input (no depth, no poses, ...);
    - :meth:`extras`: fields the source adds to a frame's JSON record (a bag: ``stamp_ns``, ``frame_id``).
    """

    names: list[str]
    camera: CameraIntrinsics
    poses: dict[str, np.ndarray]
    has_depth: bool

    def check_all(self) -> None: ...

    def load(self, name: str) -> Frame: ...

    def notes(self) -> list[str]: ...

    def extras(self, name: str) -> JsonObject: ...
