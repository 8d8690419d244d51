"""The MuJoCo greenhouse: robot (mobile base + 6-DoF arm + gripper + wrist camera) and a plant.

:class:`SimWorld` builds the model with ``mujoco.MjSpec`` from a :class:`~p2ag.sim.plant.PlantSpec`,
moves the wrist camera with inverse kinematics, and renders RGB, metric depth and per-instance
fruit ids. The MuJoCo world frame **is** the pipeline's robot base frame (z up): the arm's base
sits at the origin on top of the mobile base, whose floor is at ``z = FLOOR_Z``.

Names (all constants of this module; ids via ``world.model`` and ``mujoco.mj_name2id``):

- arm joints ``ARM_JOINTS`` = shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3
  (hinges, UR5e-like link lengths d1 0.1625, a2 0.425, a3 0.3922, d4 0.1333, d5 0.0997,
  d6 0.0996 m) with position actuators of the same names ``ARM_ACTUATORS`` (kp 4000, the arm
  bodies are gravity compensated);
- gripper: slide joints ``GRIPPER_JOINTS`` = finger_left, finger_right (0 = closed, 0.045 =
  open, each finger moves outward along the tool x axis), position actuators of the same names,
  finger collision geoms ``finger_left_pad``, ``finger_right_pad``; the tool frame is body
  ``tool`` (z = approach direction, origin at the flange), ``grasp_site`` sits between the
  finger pads;
- camera: site ``camera_cv`` (the OpenCV optical frame, ``T_base_cam``), MuJoCo cameras
  ``wrist_cam`` (left / RGB-D) and ``wrist_cam_right`` (stereo partner, ``STEREO_BASELINE_M`` to
  the right along the optical x);
- fruit ``k``: body ``fruit_{k}`` with a free joint ``fruit_{k}_free``, geom ``fruit_{k}`` (the
  ellipsoid that defines its mask), calyx geoms ``fruit_{k}_calyx*``, held to the plant by the
  active weld equality ``fruit_{k}_weld`` (switch it off with ``world.detach_fruit(k)`` or
  ``model.eq_active0`` / ``data.eq_active``). Fruit collide with the finger pads only
  (contype 2 / conaffinity 1 vs. pads contype 1 / conaffinity 2); stems and leaves do not collide.

The module is split by concern: :mod:`p2ag.sim.gl` (OpenGL bootstrap), :mod:`p2ag.sim.assets`
(meshes and textures), :mod:`p2ag.sim.build` (the MjSpec and the one owner of the physics
settings), :mod:`p2ag.sim.ik` (inverse kinematics), :mod:`p2ag.sim.render` (rendering); this
module holds :class:`SimWorld`, which puts them together.

Rendering: shadows and reflections off; the camera pose used for rendering is the forward
kinematics of the arm, and it is the ground truth ``T_base_cam`` returned with every render.
"""

from __future__ import annotations

import numpy as np

from p2ag.geometry.transforms import make_transform
from p2ag.sim.build import (ARM_ACTUATORS, ARM_JOINTS, CAMERA_OFFSET_TOOL, DEPTH_MODES, FLOOR_Z, FRUIT_GROUP,  # noqa: F401
                            GRIPPER_ACTUATORS, GRIPPER_JOINTS, GRIPPER_OPEN_M, LIGHT_COLOURS, READY_QPOS, STEREO_BASELINE_M, build_spec,
                            draw_light_colour)
from p2ag.sim.gl import GLContextError, mujoco  # noqa: F401
from p2ag.sim.ik import IKResult, rotation_error, solve_ik  # noqa: F401
from p2ag.sim.plant import PlantSpec
from p2ag.sim.render import RenderResult, WristCamera  # noqa: F401
from p2ag.types import CameraIntrinsics

__all__ = ["SimWorld", "IKResult", "RenderResult", "GLContextError", "rotation_error", "ARM_JOINTS", "ARM_ACTUATORS",
           "GRIPPER_JOINTS", "GRIPPER_ACTUATORS", "GRIPPER_OPEN_M", "STEREO_BASELINE_M", "DEPTH_MODES", "READY_QPOS", "FLOOR_Z"]


# ----------------------------------------------------------------------------- world
class SimWorld:
    """Greenhouse + robot + one plant, with IK, rendering and ground truth (see module doc).

    ``SimWorld(plant, scene_seed)``; ``world.model`` / ``world.data`` are the MuJoCo objects.
    """

    def __init__(self, plant: PlantSpec, scene_seed: int = 0, neighbours: bool = True, max_size: tuple[int, int] = (1280, 960),
                 light_colours: bool = False):
        self.plant = plant
        self.spec, self.lighting = build_spec(plant, scene_seed, neighbours, max_size, light_colours)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.arm_qpos_adr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        self.arm_dof_adr = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        self.arm_range = np.array([m.jnt_range[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        self.arm_actuator_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in ARM_ACTUATORS])
        self.gripper_qpos_adr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in GRIPPER_JOINTS])
        self.gripper_actuator_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in GRIPPER_ACTUATORS])
        self.camera_site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "camera_cv")
        self.camera_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "wrist_cam")
        self.camera_right_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "wrist_cam_right")
        # geom id -> fruit id lookup (fruit ellipsoid only; calyx is not part of the mask)
        self.geom_fruit_id = np.zeros(m.ngeom + 1, dtype=np.uint16)
        self.fruit_geom_id: dict[int, int] = {}
        self.fruit_body_id: dict[int, int] = {}
        self.fruit_weld_id: dict[int, int] = {}
        for f in plant.fruits:
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"fruit_{f.id}")
            self.geom_fruit_id[gid] = f.id
            self.fruit_geom_id[f.id] = gid
            self.fruit_body_id[f.id] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"fruit_{f.id}")
            self.fruit_weld_id[f.id] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"fruit_{f.id}_weld")
        self.set_arm_qpos(READY_QPOS)
        self.set_gripper(GRIPPER_OPEN_M)
        self.camera = WristCamera(self)

    # ------------------------------------------------------------------ arm

    # ------------------------------------------------------------------ arm
    def set_arm_qpos(self, q: np.ndarray) -> None:
        """Kinematic mode: put the arm at ``q`` (and its actuators' targets there), run FK."""
        q = np.asarray(q, dtype=np.float64).reshape(6)
        self.data.qpos[self.arm_qpos_adr] = q
        self.data.ctrl[self.arm_actuator_ids] = q
        mujoco.mj_forward(self.model, self.data)

    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self.arm_qpos_adr].copy()

    def set_gripper(self, opening_m: float) -> None:
        """Kinematic mode: each finger ``opening_m`` out from the centre (0 = closed), no finger
        force (the finger actuators are force actuators, see :mod:`p2ag.sim.build`)."""
        o = float(np.clip(opening_m, 0.0, GRIPPER_OPEN_M))
        self.data.qpos[self.gripper_qpos_adr] = o
        self.data.ctrl[self.gripper_actuator_ids] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def detach_fruit(self, fruit_id: int) -> None:
        """Switch off the weld that holds fruit ``fruit_id`` to its peduncle."""
        self.data.eq_active[self.fruit_weld_id[fruit_id]] = 0

    def site_pose(self, site_id: int) -> np.ndarray:
        return make_transform(self.data.site_xmat[site_id].reshape(3, 3), self.data.site_xpos[site_id])

    def camera_pose(self) -> np.ndarray:
        """``T_base_cam`` of the wrist camera (OpenCV optical frame) from forward kinematics."""
        return self.site_pose(self.camera_site_id)

    def solve_ik(self, T_target: np.ndarray, **kwargs) -> IKResult:
        """:func:`p2ag.sim.ik.solve_ik` for this world (the arm is left where it was)."""
        return solve_ik(self, T_target, **kwargs)

    def move_camera_to(self, T_base_cam: np.ndarray, **ik_kwargs) -> IKResult:
        """IK for the wrist camera; on success the arm is left there (kinematically). When the
        pose cannot be reached (``ok`` False) the arm does not move and the result says by how
        much the best attempt missed."""
        res = self.solve_ik(T_base_cam, **ik_kwargs)
        if res.ok:
            self.set_arm_qpos(res.qpos)
            res.T_base_cam = self.camera_pose()
        return res

    # ------------------------------------------------------------------ rendering
    def render(self, camera: CameraIntrinsics, depth_mode: str = "ideal", rng: np.random.Generator | None = None,
               camera_effects: bool = False) -> RenderResult:
        """:meth:`p2ag.sim.render.WristCamera.render` from the arm's current pose."""
        return self.camera.render(camera, depth_mode, rng, camera_effects)

    def close(self) -> None:
        self.camera.close()

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
