"""The physics of the harvest: :class:`HarvestWorld` (a :class:`~p2ag.sim.scene.SimWorld` with
force-controlled fingers, peduncles that carry the fruit's weight and break above their force,
fruit positions), and :class:`PickPhysics`, what really happened in an attempt (for the oracle)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from p2ag.sim.build import GRIPPER_OPEN_M
from p2ag.sim.config import CRATE_Z, HarvestConfig
from p2ag.sim.gl import mujoco
from p2ag.sim.scene import SimWorld
from p2ag.types import HarvestPlan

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

