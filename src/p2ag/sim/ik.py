"""Inverse kinematics of the simulated arm: damped least squares on MuJoCo's site Jacobian."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from p2ag.sim.build import _ALT_QPOS, DECK_HALF_Y, DECK_TOP_Z, DECK_X, FLOOR_Z, READY_QPOS
from p2ag.sim.gl import mujoco
from p2ag.sim.world import MjWorld


@dataclass
class IKResult:
    """Outcome of :meth:`SimWorld.move_camera_to`. ``T_base_cam`` is the pose actually reached
    (forward kinematics), whether or not ``ok``."""

    ok: bool
    position_error_m: float
    rotation_error_rad: float
    T_base_cam: np.ndarray
    qpos: np.ndarray
    iterations: int

    @property
    def error(self) -> float:
        return self.position_error_m



def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (base frame) that rotates R onto R_target."""
    E = R_target @ R.T
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, E.reshape(9))
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v



#: solve_ik gives up a start after STALL_ITERS iterations that took off less than STALL_GAIN of the
#: error, while the error is still over STALL_FAR tolerances (an unreachable pose used to take every
#: start's whole budget of iterations).
STALL_ITERS, STALL_GAIN, STALL_FAR = 12, 0.02, 20.0


def solve_ik(world: MjWorld, T_target: np.ndarray, site_id: int | None = None, q_start: np.ndarray | None = None,
             tol_pos: float = 5e-4, tol_rot: float = math.radians(0.3), max_iter: int = 150, restarts: int = 6,
             damping: float = 0.03) -> IKResult:
    """Damped least squares on MuJoCo's site Jacobian, with deterministic restarts.

    Does not leave the arm at the solution: it restores the arm's current pose (use
    :meth:`~p2ag.sim.scene.SimWorld.move_camera_to` to move). Joint limits are respected by clamping.
    """
    model, d = world.model, world.data
    site_id = world.camera_site_id if site_id is None else site_id
    T_target = np.asarray(T_target, dtype=np.float64)
    q_saved = world.arm_qpos()
    starts = [q_saved if q_start is None else np.asarray(q_start, float), READY_QPOS, _ALT_QPOS]
    rs = np.random.default_rng(1234)
    for _ in range(restarts):
        starts.append(READY_QPOS + rs.uniform(-1.0, 1.0, 6))
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    best: IKResult | None = None
    lo, hi = world.arm_range[:, 0], world.arm_range[:, 1]
    for qi in starts:
        q = np.clip(np.array(qi, dtype=np.float64), lo, hi)
        it = 0
        history: list[float] = []
        for it in range(max_iter):
            d.qpos[world.arm_qpos_adr] = q
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            e_p = T_target[:3, 3] - d.site_xpos[site_id]
            e_r = rotation_error(T_target[:3, :3], d.site_xmat[site_id].reshape(3, 3))
            err_p, err_r = float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r))
            if err_p < tol_pos * 0.2 and err_r < tol_rot * 0.2:
                break
            # a start stuck far from the target (out of reach, or a joint limit in the way) stops
            # early: STALL_ITERS iterations that took off less than STALL_GAIN of the error
            history.append(err_p + 0.1 * err_r)
            if (len(history) > STALL_ITERS and history[-1] > STALL_FAR * (tol_pos + 0.1 * tol_rot)
                    and history[-1] > (1.0 - STALL_GAIN) * history[-1 - STALL_ITERS]):
                break
            mujoco.mj_jacSite(model, d, jacp, jacr, site_id)
            J = np.vstack([jacp[:, world.arm_dof_adr], jacr[:, world.arm_dof_adr] * 0.3])
            e = np.concatenate([e_p, e_r * 0.3])
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
            n = np.linalg.norm(dq)
            if n > 0.4:
                dq *= 0.4 / n
            q = np.clip(q + dq, lo, hi)
        d.qpos[world.arm_qpos_adr] = q
        mujoco.mj_kinematics(model, d)
        T = world.site_pose(site_id)
        ep = float(np.linalg.norm(T_target[:3, 3] - T[:3, 3]))
        er = float(np.linalg.norm(rotation_error(T_target[:3, :3], T[:3, :3])))
        res = IKResult(ep < tol_pos and er < tol_rot, ep, er, T, q.copy(), it + 1)
        if best is None or (res.ok and not best.ok) or (res.ok == best.ok and ep + 0.1 * er < best.position_error_m + 0.1 * best.rotation_error_rad):
            best = res
        if res.ok and arm_clear(world, q):
            best = res
            break
    world.set_arm_qpos(q_saved)
    assert best is not None
    return best


#: How far a link's joint centre must stay above the floor, and outside the deck's footprint
#: (about a link's radius).
LINK_CLEARANCE_M = 0.05
#: The lowest a link's joint centre may be over the deck: -0.05 m, the rule that held everywhere
#: before, kept over the deck so that the camera's IK answers there do not change.
OVER_DECK_MIN_Z = DECK_TOP_Z - 0.03


def arm_clear(world: MjWorld, q: np.ndarray) -> bool:
    """The elbow and wrist stay out of the mobile base (above its deck where they are over it)
    and above the floor; beyond the deck's front edge they may go lower, towards low fruit."""
    world.data.qpos[world.arm_qpos_adr] = q
    mujoco.mj_kinematics(world.model, world.data)
    r = LINK_CLEARANCE_M
    for name in ("elbow_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"):
        bid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, name)
        x, y, z = world.data.xpos[bid]
        if z < FLOOR_Z + r:
            return False
        over_deck = DECK_X[0] - r <= x <= DECK_X[1] + r and abs(y) <= DECK_HALF_Y + r
        if over_deck and z < OVER_DECK_MIN_Z:
            return False
    return True
