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
:class:`GroundTruthPerception` (the renderer's masks and true labels) is a perception for
evaluation that reads them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from p2ag import LABELS
from p2ag.decision.grasp import GraspConfig
from p2ag.errors import InputError
from p2ag.geometry.measure import measure
from p2ag.harvest.records import PickReport
from p2ag.models import MODELS_DIR
from p2ag.pipeline import FrameResult, Pipeline
from p2ag.sim.build import _ALT_QPOS, CAMERA_OFFSET_TOOL, GRASP_SITE_TOOL, GRIPPER_OPEN_M, READY_QPOS
from p2ag.sim.gl import mujoco
from p2ag.sim.render import RenderResult
from p2ag.sim.scene import SimWorld
from p2ag.types import CameraIntrinsics, Frame, HarvestPlan, Instances

CRATE_Z = -5.0
#: The approach and the pull are straight tool lines, solved by IK every LINE_STEP_M at most.
LINE_STEP_M = 0.01
#: A joint that moves more than this between neighbouring waypoints means a change of configuration.
MAX_JOINT_STEP_RAD = 0.25
#: The ripeness classifier calibrated for the simulated robot's camera and light (trained on its own
#: quarter-sphere views of plants that no evaluation uses; src/p2ag/models/ripeness_MODEL_CARD.md). The
#: pipeline on this robot uses it when it is shipped, as a harvester team would calibrate theirs.
CAMERA_CLASSIFIER = MODELS_DIR / "ripeness_simcam_lr.npz"


@dataclass
class HarvestConfig:
    """The simulated robot's sensor, views and gripper physics, and the loop's limits."""

    depth_mode: str = "ideal"
    image_size: tuple[int, int] = (640, 480)
    fov_y_deg: float = 58.0
    view_radius_m: float = 0.45
    break_force_per_kg: float = 60.0  # the peduncle gives way above this force per kg of fruit
    break_force_min_n: float = 3.0  # (own weight included; clipped to 3..15 N)
    close_force_n: float = 15.0  # per finger
    approach_s: float = 0.6
    close_s: float = 0.35
    retreat_s: float = 0.8
    max_cycles: int = 12
    finger_clearance_m: float = 0.010  # open the pads this much wider than the expected fruit radius
    min_gt_area_px: int = 40  # gt perception: smaller visible masks are not "seen"
    threshold: float | None = None  # pick threshold (model's own when None)
    confirm: bool = True  # the map loop's confirming look from the pre-grasp pose (p2ag.harvest.confirm)
    scene_seed: int | None = None  # default: the plant seed
    foliage: str = "normal"  # how crowded the plants are (p2ag.sim.plant.FOLIAGE)
    viewpoints: str = "quarter-sphere"  # the map policy's viewpoint source (p2ag.harvest.viewpoints)
    max_views: int | None = None  # views per look of random8 / nbv (default 8)

    @property
    def camera(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_fov(self.image_size[0], self.image_size[1], math.radians(self.fov_y_deg))


def sim_pipeline(threads: int = 2, classifier: Path | None = None) -> Pipeline:
    """The per-view pipeline of the simulated robot: the default segmenter and the classifier
    calibrated for its camera (:data:`CAMERA_CLASSIFIER`, else the shipped default), or ``classifier``."""
    if classifier is None and CAMERA_CLASSIFIER.is_file():
        classifier = CAMERA_CLASSIFIER
    return Pipeline.default(threads=threads, classifier_path=classifier)


def sim_grasp_config() -> GraspConfig:
    """Reach limits of the UR5e-like arm of :mod:`p2ag.sim.build`, for a horizontal grasp."""
    return GraspConfig(shoulder_base_m=(0.0, 0.0, 0.1625), reach_min_m=0.3, reach_max_m=0.98, standoff_m=0.12,
                       min_height_m=-0.45)


# ----------------------------------------------------------------------------- physics of the harvest
class HarvestWorld:
    """A :class:`~p2ag.sim.scene.SimWorld` plus what the harvest needs: the force-controlled
    fingers (force actuators, :mod:`p2ag.sim.build`), peduncle forces and breaking, fruit positions."""

    def __init__(self, world: SimWorld, config: HarvestConfig):
        self.mj = mujoco
        self.world = world
        self.cfg = config
        m = world.model
        self.grasp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grasp_site")
        self.removed: set[int] = set()
        # the peduncle: a stiff spring-damper to the fruit's rest pose, carrying its weight, that
        # breaks above break_force_n (our own model; the scene's welds are switched off)
        d = world.data
        mujoco.mj_forward(m, d)
        self._attached: set[int] = set()
        self._rest: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._dof: dict[int, int] = {}
        self._qadr: dict[int, int] = {}
        for f in world.plant.fruits:
            d.eq_active[world.fruit_weld_id[f.id]] = 0
            b = world.fruit_body_id[f.id]
            self._rest[f.id] = (d.xpos[b].copy(), d.xquat[b].copy())
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"fruit_{f.id}_free")
            self._dof[f.id] = int(m.jnt_dofadr[j])
            self._qadr[f.id] = int(m.jnt_qposadr[j])
            self._attached.add(f.id)
        # spring rates from the fruit's own mass and inertia (natural frequency ~ OMEGA): the
        # force is applied explicitly, so a fixed stiffness would go unstable on cherries
        self.omega_lin, self.omega_rot = 140.0, 90.0  # rad/s, omega * dt < 0.3
        self.break_force: dict[int, float] = {}
        for f in world.plant.fruits:
            mass = float(m.body_subtreemass[world.fruit_body_id[f.id]])
            # a bigger fruit hangs on a stronger peduncle: ~60 N/kg, 3..15 N
            self.break_force[f.id] = float(np.clip(config.break_force_per_kg * mass, config.break_force_min_n, 15.0))
        self.open_gripper()

    @property
    def fruit_ids(self) -> list[int]:
        return [f.id for f in self.world.plant.fruits]

    def fruit_center(self, fid: int) -> np.ndarray:
        return self.world.data.xpos[self.world.fruit_body_id[fid]].copy()

    def attached(self, fid: int) -> bool:
        return fid in self._attached

    def detach(self, fid: int) -> None:
        self._attached.discard(fid)
        self.world.data.xfrc_applied[self.world.fruit_body_id[fid]] = 0

    def peduncle_forces(self) -> dict[int, float]:
        """Apply each attached fruit's peduncle force; returns its magnitude (N) per fruit."""
        mj = self.mj
        m, d = self.world.model, self.world.data
        out = {}
        for fid in self._attached:
            b = self.world.fruit_body_id[fid]
            x0, q0 = self._rest[fid]
            dof = self._dof[fid]
            mass = float(m.body_subtreemass[b])
            v = d.qvel[dof: dof + 3]
            R = d.xmat[b].reshape(3, 3)
            w_world = R @ d.qvel[dof + 3: dof + 6]
            k_lin = mass * self.omega_lin**2
            F = k_lin * (x0 - d.xpos[b]) - 2.0 * mass * self.omega_lin * v - mass * m.opt.gravity
            qerr = np.zeros(4)
            qinv = np.zeros(4)
            mj.mju_negQuat(qinv, d.xquat[b])
            mj.mju_mulQuat(qerr, q0, qinv)
            rv = np.zeros(3)
            mj.mju_quat2Vel(rv, qerr, 1.0)
            inertia = float(np.max(m.body_inertia[b]))
            Tq = inertia * self.omega_rot**2 * rv - 2.0 * inertia * self.omega_rot * w_world
            d.xfrc_applied[b, :3] = F
            d.xfrc_applied[b, 3:] = Tq
            out[fid] = float(np.linalg.norm(F))
        return out

    def settle_fruits(self) -> None:
        """Put every attached fruit back at rest (kinematic pauses between physics segments)."""
        d = self.world.data
        for fid in self._attached:
            x0, q0 = self._rest[fid]
            a = self._qadr[fid]
            d.qpos[a: a + 3] = x0
            d.qpos[a + 3: a + 7] = q0
            d.qvel[self._dof[fid]: self._dof[fid] + 6] = 0
        self.mj.mj_forward(self.world.model, d)

    def open_gripper(self, opening_m: float | None = None) -> None:
        """Kinematically open each finger to ``opening_m`` (fully open when None)."""
        d = self.world.data
        q = GRIPPER_OPEN_M if opening_m is None else float(np.clip(opening_m, 0.0, GRIPPER_OPEN_M))
        d.qpos[self.world.gripper_qpos_adr] = q
        d.qvel[:] = 0
        d.ctrl[self.world.gripper_actuator_ids] = 0.0
        self.mj.mj_forward(self.world.model, d)

    def remove_fruit(self, fid: int) -> None:
        """Put a fruit in the crate: detach it and park it far below the scene."""
        w = self.world
        self.detach(fid)
        adr = self._qadr[fid]
        w.data.qpos[adr: adr + 3] = [0.0, 3.0 + 0.2 * fid, CRATE_Z]
        w.data.qvel[self._dof[fid]: self._dof[fid] + 6] = 0
        self.removed.add(fid)
        self.mj.mj_forward(w.model, w.data)

    def freeze_fruits(self) -> None:
        """Stop free (detached) fruit from falling while the arm looks (kinematic pauses)."""
        for fid in self.fruit_ids:
            if fid in self.removed or self.attached(fid):
                continue
            self.remove_fruit(fid)
        self.settle_fruits()

    def ik(self, T_base_tool: np.ndarray, q_start: np.ndarray | None = None):
        return self.world.solve_ik(T_base_tool, site_id=self.grasp_site, q_start=q_start, restarts=3)

    def in_gripper(self, fid: int) -> bool:
        T = self.world.site_pose(self.grasp_site)
        p = self.fruit_center(fid)
        local = T[:3, :3].T @ (p - T[:3, 3])
        f = self.world.plant.fruit(fid)
        return abs(local[0]) < 0.02 and abs(local[1]) < 0.03 and abs(local[2]) < float(max(f.radii_m)) + 0.03 and \
            not self.attached(fid)

    # --------------------------------------------------------------- physics
    def run_segment(self, q_from: np.ndarray, q_to: np.ndarray, duration_s: float, finger_force: float | None,
                    log: dict[str, Any], finger_hold_m: float | None = None) -> None:
        """:meth:`run_path` from ``q_from`` to ``q_to`` (a straight line in joint space)."""
        self.run_path([q_from, q_to], duration_s, finger_force, log, finger_hold_m)

    def run_path(self, path: Sequence[np.ndarray], duration_s: float, finger_force: float | None,
                 log: dict[str, Any], finger_hold_m: float | None = None) -> None:
        """Step the physics for ``duration_s`` with the arm's targets moving along the joint
        configurations ``path`` (piecewise linear, one smoothstep over the whole path, at rest for
        its last fifth) and the fingers pushed with ``finger_force`` (negative closes) or, when it
        is None, held at ``finger_hold_m`` by a PD loop; breaks peduncles above their break force
        as it goes."""
        w = self.world
        m, d = w.model, w.data
        qs = np.asarray(path, dtype=np.float64).reshape(len(path), -1)
        n = max(1, int(round(duration_s / m.opt.timestep)))
        if finger_force is not None:
            d.ctrl[w.gripper_actuator_ids] = finger_force
        gq, gv = w.gripper_qpos_adr, [m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in w.gripper_actuator_ids]
        for k in range(n):
            if finger_force is None:
                d.ctrl[w.gripper_actuator_ids] = np.clip(300.0 * (finger_hold_m - d.qpos[gq]) - 8.0 * d.qvel[gv], -40, 40)
            s = min(1.0, (k + 1) / (0.8 * n))
            u = s * s * (3 - 2 * s) * (len(qs) - 1)
            i = min(int(u), len(qs) - 2) if len(qs) > 1 else 0
            d.ctrl[w.arm_actuator_ids] = qs[i] if len(qs) == 1 else qs[i] + (u - i) * (qs[i + 1] - qs[i])
            for fid, force in self.peduncle_forces().items():
                if force > self.break_force[fid]:
                    self.detach(fid)
                    log.setdefault("detached", []).append({"fruit": fid, "force_n": round(force, 2), "t_step": k})
            self.mj.mj_step(m, d)



def plan_radius(plan: HarvestPlan) -> float:
    """The fruit radius a plan expects (HarvestPlan.target_radius_m, else 45 mm: fully open)."""
    r = getattr(plan, "target_radius_m", None)
    return 0.045 if r is None else float(r)


@dataclass
class PickPhysics:
    """What really happened in an attempt (for the oracle; the loop gets a :class:`PickReport`)."""

    came_off: list[int]  # fruit whose peduncle broke (target or not)
    held: list[int]  # of those, the ones between the fingers after the retreat
    detached: list[dict[str, Any]] = field(default_factory=list)  # when and under what force each came off
    in_tool_m: dict[int, list[float]] = field(default_factory=dict)  # fruit near the gripper, in the grasp-site frame
    fingers_m: list[float] | None = None


class SimRobot:
    """The simulated arm as a :class:`~p2ag.harvest.robot.Robot` (see the module doc)."""

    def __init__(self, world: SimWorld, config: HarvestConfig | None = None, seed: int = 0):
        self.cfg = config or HarvestConfig()
        self.world = world
        self.hw = HarvestWorld(world, self.cfg)
        self.grasp_config = sim_grasp_config()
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
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]])))

            def pose_at(t: float) -> np.ndarray:
                T = np.eye(4)
                T[:3, :3] = slerp([t]).as_matrix()[0]
                T[:3, 3] = (1 - t) * A[:3, 3] + t * B[:3, 3]
                return T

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


# ----------------------------------------------------------------------------- gt perception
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


PERCEPTIONS = ("pipeline", "gt")


def make_perception(kind: str, robot: SimRobot, pipeline: Pipeline | None = None) -> Any:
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
