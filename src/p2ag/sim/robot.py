"""The simulated robot: the MuJoCo arm with its wrist camera as a :class:`~p2ag.harvest.robot.Robot`.

:class:`SimRobot` moves the camera by IK, renders RGB-D (ideal, noisy or stereo depth), checks
reach by IK, and carries out a plan under physics:

- the arm goes (kinematically) to the pre-grasp pose, then under physics approaches in a straight
  line along the tool z (IK waypoints every centimetre: :meth:`SimRobot.line_path`), closes the
  fingers with a set force and pulls back along the same line; a plan whose straight approach the
  arm cannot follow without changing its configuration is refused;
- a fruit's peduncle (a stiff spring-damper to its rest pose carrying its weight; the scene's
  weld equalities are switched off) gives way when it carries more than its break force (60 N
  per kg of fruit, 3 to 15 N); any fruit can come off: a neighbour pushed too hard is knocked off;
- fruit that came off go into the crate (parked below the scene) before the next look.

The robot reports what a real one could know (``picked`` when a fruit is between the fingers
after the retreat). What really happened (which fruit came off, where the target sits in the
gripper) is kept in :attr:`SimRobot.last_pick` for the oracle (:mod:`p2ag.sim.oracle`), and the
renders behind each capture in :meth:`SimRobot.render_of`; neither is handed to the loop.
:class:`~p2ag.sim.perception.GroundTruthPerception` (the renderer's masks and true labels) is a
perception for evaluation that reads them. The settings are in :mod:`p2ag.sim.config`, the physics
of the fingers and peduncles in :mod:`p2ag.sim.physics`.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from p2ag.geometry.transforms import interpolate_pose
from p2ag.harvest.records import PickReport
from p2ag.sim.build import _ALT_QPOS, CAMERA_OFFSET_TOOL, GRASP_SITE_TOOL, READY_QPOS
from p2ag.sim.config import LINE_STEP_M, MAX_JOINT_STEP_RAD, HarvestConfig, sim_grasp_config
from p2ag.sim.physics import HarvestWorld, PickPhysics, plan_radius
from p2ag.sim.render import RenderResult
from p2ag.sim.scene import SimWorld
from p2ag.types import Frame, HarvestPlan


class SimRobot:
    """The simulated arm as a :class:`~p2ag.harvest.robot.Robot` (see the module doc)."""

    def __init__(self, world: SimWorld, config: HarvestConfig | None = None, seed: int = 0):
        self.cfg = config or HarvestConfig()
        self.world = world
        self.hw = HarvestWorld(world, self.cfg)
        self.grasp_config = sim_grasp_config(self.cfg)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xA11]))
        self.last_pick: PickPhysics | None = None
        #: the tool (grasp site) in the camera frame: ``T_base_tool = T_base_cam @ T_cam_tool`` (same axes)
        self.T_cam_tool = np.eye(4)
        self.T_cam_tool[:3, 3] = GRASP_SITE_TOOL - CAMERA_OFFSET_TOOL
        self._renders: list[tuple[Frame, RenderResult]] = []

    # ------------------------------------------------------------------ Robot
    def move_camera(self, T_base_cam: np.ndarray) -> bool:
        self.hw.freeze_fruits()
        res = self.world.move_camera_to(T_base_cam)
        if not res.ok:  # take the best attempt: the true pose comes with the render
            self.world.set_arm_qpos(res.qpos)
        return bool(res.ok)

    def capture(self) -> Frame:
        rr = self.world.render(self.cfg.camera, self.cfg.depth_mode, self.rng)
        frame = Frame(rgb=rr.rgb, camera=rr.camera, depth_m=rr.depth_m, T_base_cam=rr.T_base_cam, name="wrist")
        self._renders = self._renders[-15:] + [(frame, rr)]
        return frame

    def can_reach(self, poses: Sequence[np.ndarray]) -> bool:
        """Whether the tool reaches the first pose and moves from each pose to the next in a
        straight line (:meth:`line_path`)."""
        return self.line_path(poses)[0] is not None

    def line_path(self, poses: Sequence[np.ndarray]) -> tuple[list[np.ndarray] | None, str]:
        """Joint configurations that take the tool to ``poses[0]`` and then along straight lines
        (positions interpolated, orientations slerped) through the others, one every
        :data:`LINE_STEP_M` at most, each solved by IK from the one before; ``(None, why)`` when a
        pose is out of reach or the arm would have to change its configuration on the way (a
        joint moving more than :data:`MAX_JOINT_STEP_RAD` between neighbouring waypoints), as an
        industrial arm's linear move refuses to go through a singularity. Joint-space
        interpolation between the end poses alone can swing the tool far off the line: through
        the plant."""
        if not len(poses):
            return [], ""
        first = self.hw.ik(poses[0])
        if not first.ok:
            return None, f"{'pre-grasp' if len(poses) > 1 else 'pose'} out of reach ({first.position_error_m * 1000:.0f} mm)"
        path, why = self._follow(first.qpos, poses)
        if path is None:  # the arm's other configurations at the first pose (e.g. the other elbow) may follow the line
            tried = [first.qpos]
            for seed in (READY_QPOS, _ALT_QPOS):
                res = self.hw.ik(poses[0], q_start=seed)
                if not res.ok or min(float(np.max(np.abs(res.qpos - q))) for q in tried) < 0.3:
                    continue
                tried.append(res.qpos)
                path, _ = self._follow(res.qpos, poses)
                if path is not None:
                    break
        return path, ("" if path is not None else why)

    def _follow(self, q0: np.ndarray, poses: Sequence[np.ndarray]) -> tuple[list[np.ndarray] | None, str]:
        """:meth:`line_path` from the configuration ``q0`` at ``poses[0]``."""
        path = [q0]
        for A, B in zip(poses[:-1], poses[1:]):
            A, B = np.asarray(A, float), np.asarray(B, float)
            n = max(1, int(math.ceil(float(np.linalg.norm(B[:3, 3] - A[:3, 3])) / LINE_STEP_M)))

            def pose_at(t: float, A: np.ndarray = A, B: np.ndarray = B) -> np.ndarray:
                return interpolate_pose(A, B, t)

            def step(q: np.ndarray, t0: float, t1: float, depth: int = 0) -> tuple[list[np.ndarray] | None, str]:
                # near a singularity the joints move fast for a small tool step, and the solver needs
                # a closer start: halve the step (up to 1/16) before calling the line impossible
                res = self.hw.ik(pose_at(t1), q_start=q)
                if res.ok and float(np.max(np.abs(res.qpos - q))) <= MAX_JOINT_STEP_RAD:
                    return [res.qpos], ""
                if depth >= 4:
                    if not res.ok:
                        return None, f"grasp out of reach on the straight approach ({res.position_error_m * 1000:.0f} mm)"
                    return None, "no straight approach: the arm would have to change its configuration on the way"
                tm = 0.5 * (t0 + t1)
                first, why = step(q, t0, tm, depth + 1)
                if first is None:
                    return None, why
                second, why = step(first[-1], tm, t1, depth + 1)
                return (None, why) if second is None else (first + second, "")

            for k in range(1, n + 1):
                qs, why = step(path[-1], (k - 1) / n, k / n)
                if qs is None:
                    return None, why
                path.extend(qs)
        return path, ""

    def execute(self, plan: HarvestPlan) -> PickReport:
        """Pre-grasp (kinematic), approach, close, pull and retreat (physics)."""
        t0 = time.perf_counter()
        self.last_pick = None
        hw, w, cfg = self.hw, self.world, self.cfg
        if plan.T_base_pregrasp is None or plan.T_base_grasp is None:
            return PickReport("refused", "the plan has no grasp poses")
        path, why = self.line_path([plan.T_base_pregrasp, plan.T_base_grasp])
        if path is None:
            return PickReport("refused", why, time.perf_counter() - t0)
        before = {fid for fid in hw.fruit_ids if hw.attached(fid)}
        w.set_arm_qpos(path[0])
        # open just enough for the fruit the plan expects (pads' inner faces 12 mm + q from the axis)
        opening = float(np.clip(plan_radius(plan) + cfg.finger_clearance_m - 0.012, 0.004, 0.045))
        hw.open_gripper(opening)
        hw.settle_fruits()
        log: dict[str, Any] = {}
        q_pre, q_grasp = path[0], path[-1]
        hw.run_path(path, cfg.approach_s, None, log, finger_hold_m=opening)  # straight along the tool z
        hw.run_segment(q_grasp, q_grasp, cfg.close_s, -cfg.close_force_n, log)
        # pull straight back along the approach (the peduncle breaks under the pull), then retreat
        hw.run_path(path[::-1], cfg.retreat_s, -cfg.close_force_n, log)
        hw.run_segment(q_pre, q_pre, 0.15, -cfg.close_force_n, log)
        after = {fid for fid in hw.fruit_ids if hw.attached(fid)}
        came_off = sorted(before - after)
        T = w.site_pose(hw.grasp_site)
        near = [fid for fid in hw.fruit_ids if fid not in hw.removed and
                (fid in came_off or float(np.linalg.norm(hw.fruit_center(fid) - T[:3, 3])) < 0.15)]
        in_tool = {fid: [round(float(x), 4) for x in T[:3, :3].T @ (hw.fruit_center(fid) - T[:3, 3])] for fid in near}
        held = [fid for fid in came_off if hw.in_gripper(fid)]
        self.last_pick = PickPhysics(came_off, held, log.get("detached", []), in_tool,
                                     [round(float(x), 4) for x in w.data.qpos[w.gripper_qpos_adr]])
        for fid in came_off:
            hw.remove_fruit(fid)
        w.set_arm_qpos(q_pre)
        hw.open_gripper()
        others = len(came_off) - len(held)
        extra = f"; {others} other fruit came off" if others else ""
        if held:
            return PickReport("picked", "a fruit is between the fingers after the retreat" + extra, time.perf_counter() - t0)
        return PickReport("missed", ("nothing came off" if not came_off else "nothing in the gripper after the retreat") + extra,
                          time.perf_counter() - t0)

    # ------------------------------------------------------------------ for the oracle
    def render_of(self, frame: Frame) -> RenderResult:
        """The render behind a captured frame (its instance ids are ground truth: oracle only)."""
        for f, rr in reversed(self._renders):
            if f is frame:
                return rr
        raise KeyError("this frame was not captured by this robot (or is too old)")

    @property
    def removed(self) -> set[int]:
        """True ids of the fruit taken off the plant so far."""
        return self.hw.removed

