"""Closed-loop harvest in simulation: look from the four viewpoints, map, decide, pick, repeat.

One cycle:

1. the wrist camera visits ``left, centre, right, top`` on the quarter sphere around the plant
   (IK; when a stop is out of reach the arm takes its best attempt and the real pose is used);
2. the perception (the default :class:`~p2ag.pipeline.Pipeline`, or ``gt``: the renderer's own
   instance masks and the true labels) measures every fruit, and the semantic map fuses them;
3. the pick model scores the fruits and the grasp planner plans the best one (or "no pick");
4. the arm goes (kinematically) to the pre-grasp pose, then under physics approaches along the
   tool z, closes the fingers with a set force, pulls back: a fruit's peduncle (modelled here as
   a stiff spring-damper to its rest pose that carries its weight; the scene's weld equalities
   are switched off) gives way when it carries more than its break force (60 N per kg of fruit, 3 to 15 N) (any fruit: a
   neighbour pushed too hard is knocked off), and the arm retreats to the pre-grasp pose.

A pick succeeds when the target is between the fingers after the retreat and no other fruit
came off. The loop repeats until "no pick" (or ``max_cycles``). Harvested and knocked-off
fruits are removed from the scene (put in the crate) before the next look.

The gripper's position actuators are turned into force actuators here (runtime model edit of
this world only): closing with a constant force holds small fruit too.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from p2ag import LABELS
from p2ag.decision.grasp import GraspConfig, GraspPlanner, tool_pose
from p2ag.decision.pick import Decision, PickModel, decide
from p2ag.geometry.measure import measure
from p2ag.mapping.semantic_map import SemanticMap
from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
from p2ag.types import CameraIntrinsics, Frame, FruitObservation, HarvestPlan, Instances

VIEW_NAMES = ("left", "centre", "right", "top")
CRATE_Z = -5.0


@dataclass
class HarvestConfig:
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
    scene_seed: int | None = None  # default: the plant seed

    @property
    def camera(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_fov(self.image_size[0], self.image_size[1], math.radians(self.fov_y_deg))


def sim_grasp_config() -> GraspConfig:
    """Reach limits of the UR5e-like arm of :mod:`p2ag.sim.scene`, for a horizontal grasp."""
    return GraspConfig(shoulder_base_m=(0.0, 0.0, 0.1625), reach_min_m=0.3, reach_max_m=0.98, standoff_m=0.12,
                       min_height_m=-0.45)


# ----------------------------------------------------------------------------- world helpers
class HarvestWorld:
    """A :class:`~p2ag.sim.scene.SimWorld` plus what the harvest needs: force-controlled
    fingers, peduncle forces and breaking, fruit positions."""

    def __init__(self, world: Any, config: HarvestConfig):
        import mujoco

        self.mj = mujoco
        self.world = world
        self.cfg = config
        m = world.model
        # the arm's stiff position servos (kp 4000, kv 200) on light links are unstable under
        # explicit Euler at 2 ms: integrate damping implicitly (this world only)
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        # firm finger-fruit contacts: the default soft contact lets a light fruit sink 12 mm into
        # the pads and creep out of the grip; stiffer solref/solimp and a few no-slip iterations
        m.opt.noslip_iterations = 4
        firm = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("finger_left_pad", "finger_right_pad")]
        firm += list(world.fruit_geom_id.values())
        for gid in firm:
            m.geom_solref[gid] = [0.004, 1.0]
            m.geom_solimp[gid] = [0.95, 0.99, 0.001, 0.5, 2.0]
        self.grasp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grasp_site")
        # fingers: force actuators, ctrl in newtons along the opening direction
        for aid in world.gripper_actuator_ids:
            m.actuator_gaintype[aid] = mujoco.mjtGain.mjGAIN_FIXED
            m.actuator_gainprm[aid, :] = 0
            m.actuator_gainprm[aid, 0] = 1.0
            m.actuator_biastype[aid] = mujoco.mjtBias.mjBIAS_NONE
            m.actuator_biasprm[aid, :] = 0
            m.actuator_ctrlrange[aid] = [-40.0, 40.0]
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
        from p2ag.sim.scene import GRIPPER_OPEN_M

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
        d = self.world.data
        T = self.world.site_pose(self.grasp_site)
        p = self.fruit_center(fid)
        local = T[:3, :3].T @ (p - T[:3, 3])
        f = self.world.plant.fruit(fid)
        return abs(local[0]) < 0.02 and abs(local[1]) < 0.03 and abs(local[2]) < float(max(f.radii_m)) + 0.03 and \
            not self.attached(fid)

    # --------------------------------------------------------------- physics
    def run_segment(self, q_from: np.ndarray, q_to: np.ndarray, duration_s: float, finger_force: float | None,
                    target: int | None, log: dict[str, Any], finger_hold_m: float | None = None) -> None:
        """Step the physics for ``duration_s`` with the arm's targets moving q_from -> q_to
        (smoothstep) and the fingers pushed with ``finger_force`` (negative closes) or, when it is
        None, held at ``finger_hold_m`` by a PD loop; breaks
        peduncles above their break force as it goes."""
        w = self.world
        m, d = w.model, w.data
        n = max(1, int(round(duration_s / m.opt.timestep)))
        if finger_force is not None:
            d.ctrl[w.gripper_actuator_ids] = finger_force
        gq, gv = w.gripper_qpos_adr, [m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in w.gripper_actuator_ids]
        for k in range(n):
            if finger_force is None:
                d.ctrl[w.gripper_actuator_ids] = np.clip(300.0 * (finger_hold_m - d.qpos[gq]) - 8.0 * d.qvel[gv], -40, 40)
            s = min(1.0, (k + 1) / (0.8 * n))
            s = s * s * (3 - 2 * s)
            d.ctrl[w.arm_actuator_ids] = q_from + s * (q_to - q_from)
            for fid, force in self.peduncle_forces().items():
                if force > self.break_force[fid]:
                    self.detach(fid)
                    log.setdefault("detached", []).append({"fruit": fid, "force_n": round(force, 2), "t_step": k,
                                                            "target": fid == target})
            self.mj.mj_step(m, d)


@dataclass
class PickOutcome:
    success: bool
    target: int | None
    reason: str
    knocked_off: list[int] = field(default_factory=list)
    detached: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0
    target_in_tool_m: list[float] | None = None  # the target's centre in the grasp-site frame after the retreat
    fingers_m: list[float] | None = None


def plan_radius(plan: HarvestPlan) -> float:
    """The fruit radius a plan expects (HarvestPlan.target_radius_m, else 45 mm: fully open)."""
    r = getattr(plan, "target_radius_m", None)
    return 0.045 if r is None else float(r)


def execute_pick(hw: HarvestWorld, plan: HarvestPlan, target_gt: int | None) -> PickOutcome:
    """Carry out ``plan``: pre-grasp (kinematic), approach, close, pull and retreat (physics).

    ``target_gt`` is the true fruit the plan's target was matched to (None when the plan aims
    at nothing real), used only to score the outcome.
    """
    t0 = time.perf_counter()
    w = hw.world
    cfg = hw.cfg
    assert plan.T_base_pregrasp is not None and plan.T_base_grasp is not None
    ik_pre = hw.ik(plan.T_base_pregrasp)
    if not ik_pre.ok:
        return PickOutcome(False, target_gt, f"pre-grasp out of reach ({ik_pre.position_error_m * 1000:.0f} mm)", wall_s=time.perf_counter() - t0)
    ik_grasp = hw.ik(plan.T_base_grasp, q_start=ik_pre.qpos)
    if not ik_grasp.ok:
        return PickOutcome(False, target_gt, f"grasp out of reach ({ik_grasp.position_error_m * 1000:.0f} mm)", wall_s=time.perf_counter() - t0)
    before = {fid for fid in hw.fruit_ids if hw.attached(fid)}
    w.set_arm_qpos(ik_pre.qpos)
    # open just enough for the fruit the plan expects (pads' inner faces 12 mm + q from the axis)
    radius = plan_radius(plan)
    opening = float(np.clip(radius + hw.cfg.finger_clearance_m - 0.012, 0.004, 0.045))
    hw.open_gripper(opening)
    hw.settle_fruits()
    log: dict[str, Any] = {}
    q_pre, q_grasp = ik_pre.qpos, ik_grasp.qpos
    hw.run_segment(q_pre, q_grasp, cfg.approach_s, None, target_gt, log, finger_hold_m=opening)
    hw.run_segment(q_grasp, q_grasp, cfg.close_s, -cfg.close_force_n, target_gt, log)
    # pull straight back along the approach (the peduncle breaks under the pull), then retreat
    hw.run_segment(q_grasp, q_pre, cfg.retreat_s, -cfg.close_force_n, target_gt, log)
    hw.run_segment(q_pre, q_pre, 0.15, -cfg.close_force_n, target_gt, log)
    after = {fid for fid in hw.fruit_ids if hw.attached(fid)}
    came_off = sorted(before - after)
    if target_gt is not None:
        T = w.site_pose(hw.grasp_site)
        log["target_in_tool_m"] = [round(float(x), 4) for x in T[:3, :3].T @ (hw.fruit_center(target_gt) - T[:3, 3])]
        log["fingers_m"] = [round(float(x), 4) for x in w.data.qpos[w.gripper_qpos_adr]]
    held = [fid for fid in came_off if hw.in_gripper(fid)]
    knocked = [fid for fid in came_off if fid != target_gt or fid not in held]
    if target_gt is not None and target_gt in held:
        knocked = [fid for fid in came_off if fid != target_gt]
    ok = target_gt is not None and target_gt in held and not knocked
    if ok:
        reason = "picked"
    elif target_gt is None:
        reason = "target is not a real fruit"
    elif target_gt in held:
        reason = f"picked, but knocked off {knocked}"
    elif target_gt in came_off:
        reason = "detached but dropped"
    else:
        reason = "fruit not detached" if not knocked else f"missed; knocked off {knocked}"
    for fid in came_off:
        hw.remove_fruit(fid)
    w.set_arm_qpos(q_pre)
    hw.open_gripper()
    return PickOutcome(ok, target_gt, reason, knocked_off=[f for f in knocked if f != target_gt] if target_gt in held else knocked,
                       detached=log.get("detached", []), wall_s=time.perf_counter() - t0,
                       target_in_tool_m=log.get("target_in_tool_m"), fingers_m=log.get("fingers_m"))


# ----------------------------------------------------------------------------- perception
@dataclass
class ViewCapture:
    name: str
    render: Any  # RenderResult
    instances: Instances
    observations: list[FruitObservation]
    gt_ids: np.ndarray  # (N,) true fruit id of each instance (0 = none), by mask overlap
    timings_s: dict[str, float]
    ik_ok: bool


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


def overlap_ids(instances: Instances, instance_ids: np.ndarray) -> np.ndarray:
    """True fruit id behind each predicted mask (majority of its pixels), 0 when mostly background."""
    out = np.zeros(len(instances), np.int64)
    for k, m in enumerate(instances.masks):
        vals = instance_ids[m]
        if vals.size == 0:
            continue
        cnt = np.bincount(vals.astype(np.int64))
        best = int(np.argmax(cnt))
        if best != 0 and cnt[best] >= 0.5 * vals.size:
            out[k] = best
    return out


class Perception:
    """The per-view perception: ``pipeline`` (the project's default) or ``gt`` (true masks + labels)."""

    def __init__(self, kind: str = "pipeline", pipeline: Any | None = None):
        if kind not in ("pipeline", "gt"):
            raise ValueError(f"perception must be 'pipeline' or 'gt', got {kind!r}")
        self.kind = kind
        self.pipeline = pipeline
        if kind == "pipeline" and pipeline is None:
            from p2ag.pipeline import Pipeline

            self.pipeline = Pipeline.default(threads=2)

    @property
    def description(self) -> str:
        if self.kind == "gt":
            return "gt (renderer masks, true labels)"
        seg = type(self.pipeline.segmenter).__name__
        clf = type(self.pipeline.classifier).__name__ if self.pipeline.classifier is not None else "none"
        return f"pipeline ({seg} + {clf})"

    def observe(self, name: str, rr: Any, plant: Any, min_gt_area: int, removed: set[int]) -> ViewCapture:
        frame = Frame(rgb=rr.rgb, camera=rr.camera, depth_m=rr.depth_m, T_base_cam=rr.T_base_cam, name=name)
        if self.kind == "gt":
            t0 = time.perf_counter()
            inst, ids = gt_instances(rr.instance_ids, min_gt_area, removed)
            t1 = time.perf_counter()
            obs = measure(inst, frame.depth_m, frame.camera, frame.T_base_cam, view=name, keep_masks=False)
            for o in obs:
                cls = plant.fruit(int(ids[o.id])).cls
                o.label = cls
                o.label_probs = {k: float(k == cls) for k in LABELS}
            t2 = time.perf_counter()
            return ViewCapture(name, rr, inst, obs, ids, {"segmentation": t1 - t0, "classification": 0.0, "measurement": t2 - t1}, True)
        res = self.pipeline.process(frame, view=name)
        return ViewCapture(name, rr, res.instances, res.observations, overlap_ids(res.instances, rr.instance_ids), dict(res.timings_s), True)


# ----------------------------------------------------------------------------- ground truth
@dataclass
class GTFruit:
    id: int
    cls: str
    center: np.ndarray
    radius: float
    reachable: bool
    clearance_m: float
    graspable: bool  # fits the gripper's opening range

    @property
    def ripe_reachable(self) -> bool:
        return self.cls == "ripe" and self.reachable and self.graspable

    @property
    def pickable(self) -> bool:
        """The pick model's label: ripe, within reach and not blocked for the gripper."""
        return self.ripe_reachable and self.clearance_m >= 0.0


def ground_truth(hw: HarvestWorld, planner: GraspPlanner, view_positions: dict[str, np.ndarray],
                 check_ik: bool = True) -> list[GTFruit]:
    """The true state of every fruit still on the plant, with the planner's reach and
    clearance evaluated on the true geometry (IK for the best true approach)."""
    from p2ag.evaluation.harvest import gt_radius
    from p2ag.types import Fruit

    plant = hw.world.plant
    live = [f for f in plant.fruits if f.id not in hw.removed and hw.attached(f.id)]
    as_fruits = [Fruit(id=f.id, center_base_m=hw.fruit_center(f.id), radius_m=gt_radius(f.radii_m), label=f.cls, label_probs={})
                 for f in live]
    out = []
    for f, ff in zip(live, as_fruits):
        g = planner.best(ff, as_fruits, view_positions)
        reach = g is not None and g.reachable
        if reach and check_ik:
            ik_p = hw.ik(g.T_base_pregrasp)
            reach = ik_p.ok and hw.ik(g.T_base_grasp, q_start=ik_p.qpos).ok
        r_open = 0.057  # inner faces of the open pads
        graspable = 0.0125 <= float(min(f.radii_m[:2])) and float(max(f.radii_m)) < r_open - 0.004
        out.append(GTFruit(f.id, f.cls, ff.center_base_m, ff.radius_m, bool(reach),
                           float(g.clearance_m) if g is not None else -1.0, graspable))
    return out


# ----------------------------------------------------------------------------- cycles
@dataclass
class Look:
    captures: list[ViewCapture]
    semantic_map: SemanticMap
    perception_s: float  # perception + fusion (the robot's compute), no rendering
    render_s: float


def look(hw: HarvestWorld, perception: Perception, rng: np.random.Generator, centroid: np.ndarray,
         views: Sequence[str] = VIEW_NAMES) -> Look:
    cfg = hw.cfg
    cam = cfg.camera
    vps = {v.name: v for v in quarter_sphere_viewpoints(centroid, radius=cfg.view_radius_m)}
    smap = SemanticMap(seed=int(rng.integers(1 << 31)))
    caps = []
    perc = 0.0
    rend = 0.0
    hw.freeze_fruits()
    for name in views:
        t0 = time.perf_counter()
        res = hw.world.move_camera_to(vps[name].T_base_cam)
        if not res.ok:  # take the best attempt: the true pose comes with the render
            hw.world.set_arm_qpos(res.qpos)
        rr = hw.world.render(cam, cfg.depth_mode, rng)
        t1 = time.perf_counter()
        cap = perception.observe(name, rr, hw.world.plant, cfg.min_gt_area_px, hw.removed)
        cap.ik_ok = bool(res.ok)
        t2 = time.perf_counter()
        smap.add(name, cap.observations, T_base_cam=rr.T_base_cam, camera=rr.camera)
        t3 = time.perf_counter()
        cap.timings_s["fusion_add"] = t3 - t2
        caps.append(cap)
        rend += t1 - t0
        perc += t3 - t1
    t0 = time.perf_counter()
    smap.fruits()
    perc += time.perf_counter() - t0
    return Look(caps, smap, perc, rend)


def nearest_gt_id(point: np.ndarray, gt: Sequence[GTFruit]) -> int | None:
    """Id of the true fruit whose centre is nearest to ``point``, if within its radius + 1 cm."""
    best, bd = None, math.inf
    for g in gt:
        d = float(np.linalg.norm(point - g.center))
        if d < g.radius + 0.01 and d < bd:
            best, bd = g.id, d
    return best


def fruit_gt_id(fruit: Any, gt: Sequence[GTFruit]) -> int | None:
    """The true fruit a map fruit stands for: the nearest true centre within its radius + 1 cm."""
    return nearest_gt_id(fruit.center_base_m, gt)


@dataclass
class CycleRecord:
    cycle: int
    n_map: int
    decision: dict[str, Any]
    outcome: dict[str, Any] | None
    perception_s: float
    decision_s: float
    render_s: float
    pick_s: float


def harvest_plant(plant_seed: int, model: PickModel, perception: Perception, config: HarvestConfig | None = None,
                  mode: str = "map", on_cycle: Callable[[dict[str, Any]], None] | None = None,
                  world: Any | None = None, on_look: Callable[[int, Look, Any, HarvestPlan], None] | None = None) -> dict[str, Any]:
    """Harvest one simulated plant until "no pick"; returns the trial record.

    ``mode`` ``map``: the four views, the map and the pick model. ``direct``: the baseline of a
    robot without a map: one look from the centre, the nearest fruit labelled ripe, the paper's
    grasp formula on its surface point, until no ripe fruit is seen.
    """
    from p2ag.evaluation.harvest import gt_radius, map_record
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    cfg = config or HarvestConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(plant_seed), 0xA11]))
    own_world = world is None
    if world is None:
        world = SimWorld(generate_plant(plant_seed), scene_seed=cfg.scene_seed if cfg.scene_seed is not None else plant_seed)
    hw = HarvestWorld(world, cfg)
    planner = GraspPlanner(sim_grasp_config())
    centroid = world.plant.centroid_base_m
    vps = quarter_sphere_viewpoints(centroid, radius=cfg.view_radius_m)
    view_positions = {v.name: v.eye_base_m for v in vps}
    gt0 = ground_truth(hw, planner, view_positions)
    ripe_reachable = [g.id for g in gt0 if g.ripe_reachable]
    record: dict[str, Any] = {"plant_seed": int(plant_seed), "mode": mode, "n_fruits": len(gt0), "ripe_reachable": len(ripe_reachable),
                              "pickable_at_start": sum(g.pickable for g in gt0),
                              "ripe_reachable_ids": ripe_reachable, "gt": [_gt_json(g) for g in gt0], "cycles": []}
    attempts = successes = wrong = picked_rr = 0
    knocked_total: list[int] = []
    first_map: dict[str, Any] | None = None
    pick_rows: list[dict[str, Any]] = []
    failed_at: list[np.ndarray] = []  # where attempts failed (the robot's own memory, no ground truth)
    for cycle in range(cfg.max_cycles):
        gt = ground_truth(hw, planner, view_positions, check_ik=(cycle == 0))
        if cycle > 0:  # reach of the remaining fruit does not change; reuse the first IK answers
            reach0 = {g.id: g.reachable for g in gt0}
            for g in gt:
                g.reachable = reach0.get(g.id, g.reachable)
        t0 = time.perf_counter()
        lk = look(hw, perception, rng, centroid, VIEW_NAMES if mode == "map" else ("centre",))
        fruits = lk.semantic_map.fruits()
        t1 = time.perf_counter()
        def failed_twice(p: np.ndarray) -> bool:
            return sum(float(np.linalg.norm(p - q)) < 0.025 for q in failed_at) >= 2

        exclude = {f.id for f in fruits if failed_twice(f.center_base_m)}
        if mode == "map":
            dec = decide(fruits, model, planner, view_positions, threshold=cfg.threshold, exclude=exclude)
            plan = dec.plan
            # the IK has the last word on reach: drop unreachable targets and decide again
            tries = 0
            while plan.pick and tries < 4 and not _plan_reachable(hw, plan):
                exclude.add(int(plan.fruit_id))
                dec = decide(fruits, model, planner, view_positions, threshold=cfg.threshold, exclude=exclude)
                plan = dec.plan
                tries += 1
        else:
            skip = {o.id for o in lk.captures[0].observations if o.xyz_base_m is not None and failed_twice(np.asarray(o.xyz_base_m))}
            dec, plan = None, direct_plan(lk, planner, skip)
        t2 = time.perf_counter()
        if on_look is not None:
            on_look(cycle, lk, dec, plan)
        if cycle == 0:
            centers = [g.center for g in gt]
            rec, match = map_record(fruits, centers, [g.radius for g in gt], [g.cls for g in gt],
                                    _visible(lk, [g.id for g in gt]))
            first_map = rec
            if dec is not None:
                gt_by_idx = {i: gt[j] for i, j, _ in match.pairs}
                for i, f in enumerate(fruits):
                    if f.label != "ripe" and model.ripe_gate:
                        pass  # the gate answers 0 for these; they still count in accuracy
                    g = gt_by_idx.get(i)
                    pick_rows.append({"features": dec.features[f.id], "label": f.label, "y": int(g.pickable) if g else 0,
                                      "p": dec.probabilities[f.id], "gt_id": None if g is None else g.id})
        target_gt = None
        outcome = None
        if plan.pick:
            tf = next(f for f in fruits if f.id == plan.fruit_id) if mode == "map" else plan_target_fruit(plan, gt)
            target_gt = fruit_gt_id(tf, gt) if mode == "map" else tf
            attempts += 1
            out = execute_pick(hw, plan, target_gt)
            successes += int(out.success)
            picked_rr += int(out.success and target_gt in ripe_reachable)
            gtd = {g.id: g for g in gt}
            if target_gt is None or not gtd[target_gt].ripe_reachable:
                wrong += 1
            if not out.success:
                failed_at.append(np.asarray(plan.grasp_center_base_m, float))
            knocked_total.extend(out.knocked_off)
            outcome = {"success": out.success, "target_gt": target_gt, "reason": out.reason, "knocked_off": out.knocked_off,
                       "detached": out.detached, "target_in_tool_m": out.target_in_tool_m, "fingers_m": out.fingers_m,
                       "wall_s": round(out.wall_s, 3)}
        t3 = time.perf_counter()
        cyc = {"cycle": cycle, "n_map": len(fruits), "plan": {"pick": plan.pick, "fruit_id": plan.fruit_id,
               "probability": round(float(plan.probability), 4), "reason": plan.reason, "viewpoint": plan.viewpoint},
               "outcome": outcome, "perception_s": lk.perception_s, "decision_s": t2 - t1, "render_s": lk.render_s,
               "pick_s": t3 - t2, "total_s": t3 - t0}
        record["cycles"].append(cyc)
        if on_cycle:
            on_cycle(cyc)
        if not plan.pick:
            break
    left = [g for g in ground_truth(hw, planner, view_positions, check_ik=False) if g.id in ripe_reachable]
    record.update({"attempts": attempts, "successes": successes, "picked_ripe_reachable": picked_rr, "wrong_picks": wrong, "knocked_off": len(knocked_total),
                   "knocked_off_ids": knocked_total, "ripe_left": len(left), "map": first_map, "pick_rows": pick_rows})
    if own_world:
        world.close()
    return record


def _plan_reachable(hw: HarvestWorld, plan: HarvestPlan) -> bool:
    ik_p = hw.ik(plan.T_base_pregrasp)
    return bool(ik_p.ok and hw.ik(plan.T_base_grasp, q_start=ik_p.qpos).ok)


def _visible(lk: Look, gt_ids: Sequence[int]) -> list[bool]:
    seen: set[int] = set()
    for c in lk.captures:
        ids, cnt = np.unique(c.render.instance_ids, return_counts=True)
        seen |= {int(i) for i, n in zip(ids, cnt) if i != 0 and n >= 40}
    return [g in seen for g in gt_ids]


def _gt_json(g: GTFruit) -> dict[str, Any]:
    return {"id": g.id, "cls": g.cls, "center": [round(float(x), 4) for x in g.center], "radius": round(g.radius, 4),
            "reachable": g.reachable, "clearance_m": round(g.clearance_m, 4), "graspable": g.graspable, "pickable": g.pickable}


# ----------------------------------------------------------------------------- baseline
def direct_plan(lk: Look, planner: GraspPlanner, exclude: set[int]) -> HarvestPlan:
    """The robot without a map: from the centre view only, the nearest observation labelled
    ripe, grasped by the paper's formula from its surface point and width, approached along the
    camera's horizontal viewing direction."""
    from p2ag.decision.grasp import approach_angle, paper_grasp_center

    cap = lk.captures[0]
    cam_pos = cap.render.T_base_cam[:3, 3]
    ripe = [o for o in cap.observations if o.label == "ripe" and o.xyz_base_m is not None and o.depth_m is not None]
    ripe = [o for o in ripe if o.id not in exclude]
    if not ripe:
        return HarvestPlan(None, 0.0, reason="no ripe fruit seen from the centre")
    o = min(ripe, key=lambda o: float(o.depth_m))
    d = np.asarray(o.xyz_base_m) - cam_pos
    d[2] = 0
    d /= max(np.linalg.norm(d), 1e-9)
    w = float(o.width_m) if o.width_m is not None else 0.06
    center = paper_grasp_center(o.xyz_base_m, w, approach_angle(d))
    T_g = tool_pose(center, d)
    T_p = tool_pose(center - d * (planner.config.standoff_m + w / 2), d)
    return HarvestPlan(fruit_id=int(o.id), probability=1.0, reason="nearest fruit labelled ripe (centre view)", viewpoint="centre",
                       grasp_center_base_m=center, approach_dir_base=d, T_base_pregrasp=T_p, T_base_grasp=T_g,
                       reachable=planner.geometric_reach(center), target_radius_m=w / 2)


def plan_target_fruit(plan: HarvestPlan, gt: Sequence[GTFruit]) -> int | None:
    """The true fruit nearest to a baseline plan's grasp centre (within its radius + 1 cm)."""
    return nearest_gt_id(plan.grasp_center_base_m, gt)


# ----------------------------------------------------------------------------- survey (training data)
def survey_plant(plant_seed: int, perception: Perception, config: HarvestConfig | None = None,
                 model: PickModel | None = None) -> dict[str, Any]:
    """One four-view look at a fresh plant, no picking: the map's fruits with their pick-model
    features and the true "should pick" label (ripe, within reach, not blocked for the gripper).

    Returns ``{"rows": [{"features", "label", "y", "gt_id"}], "map": map record, "look": Look}``.
    """
    from p2ag.decision.pick import fallback_model
    from p2ag.evaluation.harvest import map_record
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    cfg = config or HarvestConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(plant_seed), 0x5E]))
    world = SimWorld(generate_plant(plant_seed), scene_seed=cfg.scene_seed if cfg.scene_seed is not None else plant_seed)
    try:
        hw = HarvestWorld(world, cfg)
        planner = GraspPlanner(sim_grasp_config())
        centroid = world.plant.centroid_base_m
        view_positions = {v.name: v.eye_base_m for v in quarter_sphere_viewpoints(centroid, radius=cfg.view_radius_m)}
        gt = ground_truth(hw, planner, view_positions)
        lk = look(hw, perception, rng, centroid)
        fruits = lk.semantic_map.fruits()
        dec = decide(fruits, model or fallback_model("extended"), planner, view_positions)
        rec, match = map_record(fruits, [g.center for g in gt], [g.radius for g in gt], [g.cls for g in gt],
                                _visible(lk, [g.id for g in gt]))
        gt_by_idx = {i: gt[j] for i, j, _ in match.pairs}
        rows = []
        for i, f in enumerate(fruits):
            g = gt_by_idx.get(i)
            rows.append({"plant": int(plant_seed), "features": dec.features[f.id], "label": f.label,
                         "y": int(g.pickable) if g else 0, "gt_id": None if g is None else g.id})
        return {"rows": rows, "map": rec, "look": lk, "gt": [_gt_json(g) for g in gt]}
    finally:
        world.close()
