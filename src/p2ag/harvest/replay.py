"""A robot that replays recorded views: a frame folder (camera.json with a ``T_base_cam`` per
frame) or any list of frames, e.g. from a ROS 2 bag.

Moving the camera selects the recorded frame taken nearest to the requested pose; a recording
cannot move an arm, so :meth:`ReplayRobot.execute` refuses every plan. Its reach is the grasp
planner's geometric one (the arm's limits from camera.json's optional ``"arm"`` block, see
docs/FORMATS.md), so ``p2ag plan`` answers what a robot with that arm would try.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from p2ag.decision.grasp import GraspConfig, GraspPlanner, grasp_config_from_json
from p2ag.errors import InputError
from p2ag.harvest.records import PickReport
from p2ag.io.frames import FrameFolder
from p2ag.io.jsonfile import read_json
from p2ag.mapping.viewpoints import Viewpoint
from p2ag.types import Frame, HarvestPlan

def frame_viewpoint(frame: Frame, look_ahead_m: float = 0.4) -> Viewpoint:
    """The viewpoint a recorded frame was taken from (its look-at point ``look_ahead_m`` ahead)."""
    T = np.asarray(frame.T_base_cam, float)
    return Viewpoint(frame.name, T.copy(), T[:3, 3] + look_ahead_m * T[:3, 2])


class ReplayRobot:
    """Replays recorded frames as the robot's views (see the module doc)."""

    def __init__(self, frames: Sequence[Frame], grasp_config: GraspConfig | None = None, source: str = "recording"):
        if not frames:
            raise InputError("no frames to replay", source)
        missing = [f.name for f in frames if f.T_base_cam is None]
        if missing:
            raise InputError(f"frame(s) {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''} have no T_base_cam: "
                             "views without a camera pose cannot be mapped", source)
        self.frames = list(frames)
        self.grasp_config = grasp_config or GraspConfig()
        self._planner = GraspPlanner(self.grasp_config)
        self._current = self.frames[0]
        self.source = source

    @classmethod
    def from_folder(cls, root: str | Path, views: Sequence[str] | None = None) -> "ReplayRobot":
        """The frames of a frame folder (all, or ``views`` in that order); every frame is checked
        before anything else happens."""
        root = Path(root)
        folder = FrameFolder.open(root)
        names = list(folder.names) if not views else list(views)
        unknown = [n for n in names if n not in folder.rgb_paths]
        if unknown:
            raise InputError(f"names frame(s) {unknown} that are not in rgb/ (frames: {', '.join(folder.names)})", root, option="views")
        if len(set(names)) != len(names):
            raise InputError(f"names a frame twice: {names}", root, option="views")
        cam_json = root / "camera.json"
        missing = [n for n in names if n not in folder.poses]
        if missing:
            raise InputError(f"no T_base_cam for frame(s) {', '.join(missing[:5])}: views without a camera pose cannot be "
                             'mapped (add "frames": {"NAME": {"T_base_cam": 4x4}})', cam_json)
        arm = read_json(cam_json).get("arm")
        return cls([folder.load(n) for n in names], grasp_config_from_json(arm, str(cam_json)), source=str(root))

    def viewpoints(self) -> list[Viewpoint]:
        return [frame_viewpoint(f) for f in self.frames]

    @property
    def view_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.frames)

    def move_camera(self, T_base_cam: np.ndarray) -> bool:
        T = np.asarray(T_base_cam, float)
        dist = [float(np.linalg.norm(np.asarray(f.T_base_cam)[:3, 3] - T[:3, 3])) +
                0.1 * float(np.linalg.norm(np.asarray(f.T_base_cam)[:3, :3] - T[:3, :3])) for f in self.frames]
        k = int(np.argmin(dist))
        self._current = self.frames[k]
        return dist[k] < 1e-3

    def capture(self) -> Frame:
        return self._current

    def can_reach(self, poses: Sequence[np.ndarray]) -> bool:
        return all(self._planner.geometric_reach(np.asarray(T)[:3, 3]) for T in poses)

    def execute(self, plan: HarvestPlan) -> PickReport:
        return PickReport("refused", "a recording cannot move the arm")
