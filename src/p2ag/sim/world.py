"""What the arm's IK (:mod:`p2ag.sim.ik`) and the wrist camera (:mod:`p2ag.sim.render`) need of the
simulated world: a :class:`MjWorld` protocol, implemented by :class:`p2ag.sim.scene.SimWorld`.

It sits below scene, ik and render, so that they need not import each other (scene uses ik and
render; they see the world only through this protocol).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from p2ag.sim.gl import mujoco


class MjWorld(Protocol):
    """A MuJoCo model and its data, with the arm's joint addresses and the wrist camera's ids."""

    model: "mujoco.MjModel"
    data: "mujoco.MjData"
    arm_qpos_adr: np.ndarray  # (6,) qpos addresses of the arm joints
    arm_dof_adr: np.ndarray  # (6,) dof addresses of the arm joints
    arm_range: np.ndarray  # (6, 2) joint limits, radians
    camera_site_id: int  # the wrist camera's optical-frame site
    camera_id: int  # the wrist camera (left of the stereo pair)
    camera_right_id: int  # the right camera of the stereo pair

    def arm_qpos(self) -> np.ndarray: ...

    def set_arm_qpos(self, q: np.ndarray) -> None: ...

    def site_pose(self, site_id: int) -> np.ndarray: ...
