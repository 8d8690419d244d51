"""The MuJoCo scene: names, IK, forward kinematics, rendering, ground truth, sensor models."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from p2ag.geometry.transforms import apply_transform, invert_transform
from p2ag.mapping.viewpoints import look_from, quarter_sphere_viewpoints
from p2ag.sim.scene import ARM_ACTUATORS, ARM_JOINTS, GRIPPER_ACTUATORS, GRIPPER_JOINTS, rotation_error
from p2ag.sim.sensors import noisy_depth
from p2ag.sim.truth import ray_depths, view_truth


def test_named_parts_exist(world):
    m = world.model
    for j in ARM_JOINTS + GRIPPER_JOINTS:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) >= 0
    for a in ARM_ACTUATORS + GRIPPER_ACTUATORS:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) >= 0
    for name in ("camera_cv", "grasp_site"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name) >= 0
    for f in world.plant.fruits:
        eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"fruit_{f.id}_weld")
        assert eq >= 0 and m.eq_active0[eq] == 1
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"fruit_{f.id}_free")
        assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
        # the fruit body starts where the plant spec says
        assert np.allclose(world.data.xpos[world.fruit_body_id[f.id]], f.center_base_m, atol=1e-9)


def test_weld_holds_fruit_and_detach_releases_it():
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    w = SimWorld(generate_plant(2), 2, neighbours=False)
    f = w.plant.fruits[0]
    bid = w.fruit_body_id[f.id]
    for _ in range(200):
        mujoco.mj_step(w.model, w.data)
    held = np.linalg.norm(w.data.xpos[bid] - f.center_base_m)
    w.detach_fruit(f.id)
    for _ in range(200):
        mujoco.mj_step(w.model, w.data)
    dropped = f.center_base_m[2] - w.data.xpos[bid][2]
    assert held < 2e-3
    assert dropped > 0.05  # 0.4 s of free fall is 0.78 m unless something is in the way


def test_ik_reaches_quarter_sphere_and_fk_is_ground_truth(world):
    for vp in quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.4):
        res = world.move_camera_to(vp.T_base_cam)
        assert res.ok, (vp.name, res.position_error_m, res.rotation_error_rad)
        T = world.camera_pose()
        assert np.allclose(T, res.T_base_cam)
        assert np.linalg.norm(T[:3, 3] - vp.T_base_cam[:3, 3]) < 1e-3
        assert np.linalg.norm(rotation_error(vp.T_base_cam[:3, :3], T[:3, :3])) < math.radians(0.5)
        # the MuJoCo camera is the OpenCV frame turned by diag(1, -1, -1)
        cam_R = world.data.cam_xmat[world.camera_id].reshape(3, 3)
        assert np.allclose(cam_R, T[:3, :3] @ np.diag([1, -1, -1]), atol=1e-9)
        assert np.allclose(world.data.cam_xpos[world.camera_id], T[:3, 3], atol=1e-9)


def test_unreachable_pose_is_reported_and_arm_stays(world):
    q_before = world.arm_qpos()
    far = look_from(np.array([3.0, 2.0, 1.5]), np.array([4.0, 2.0, 1.5]))
    res = world.move_camera_to(far)
    assert not res.ok and res.position_error_m > 1.0
    assert np.array_equal(world.arm_qpos(), q_before)


def test_render_outputs_and_ground_truth_agree(world, small_camera):
    cam = small_camera
    vp = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.4)[1]
    assert world.move_camera_to(vp.T_base_cam).ok
    rr = world.render(cam, "ideal")
    assert rr.rgb.shape == (120, 160, 3) and rr.rgb.dtype == np.uint8
    assert rr.depth_m.shape == (120, 160) and rr.depth_m.dtype == np.float32
    assert rr.instance_ids.dtype == np.uint16
    assert np.allclose(rr.T_base_cam, world.camera_pose())
    assert (rr.depth_m > 0).mean() > 0.95  # the greenhouse closes the scene
    truth = view_truth(world.plant.fruits, rr.instance_ids, rr.T_base_cam, cam)
    T_cam_base = invert_transform(rr.T_base_cam)
    checked = 0
    for f in world.plant.fruits:
        t = truth[f.id]
        mask = rr.instance_ids == f.id
        assert t["area_px"] == int(mask.sum())
        if t["visible_fraction"] <= 0.5:
            continue
        p = apply_transform(T_cam_base, f.center_base_m)
        u, v = cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy
        assert mask[int(round(v)), int(round(u))], f.id
        vs, us = np.nonzero(mask)
        uc, vc = int(round(us.mean())), int(round(vs.mean()))
        if mask[vc, uc]:
            z_true = ray_depths(f, rr.T_base_cam, cam, np.array([[uc, vc]]))[0]
            assert abs(rr.depth_m[vc, uc] - z_true) < 1e-3
            checked += 1
    assert checked >= 2


def test_visible_fraction_of_a_lone_fruit_is_about_one(small_camera):
    """With everything else far away, a fruit straight ahead is seen whole (up to tessellation)."""
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    plant = generate_plant(4)
    w = SimWorld(plant, 4, neighbours=False, max_size=(160, 120))
    try:
        f = max(plant.fruits, key=lambda f: f.center_base_m[0] * -1)
        eye = f.center_base_m + np.array([-0.12, 0.0, 0.0])
        res = w.move_camera_to(look_from(eye, f.center_base_m))
        assert res.ok, "plant 4's nearest fruit is no longer in reach: pick another fixed seed"
        rr = w.render(small_camera)
        t = view_truth(plant.fruits, rr.instance_ids, rr.T_base_cam, small_camera)[f.id]
        assert 0.85 < t["visible_fraction"] <= 1.0
    finally:
        w.close()


def test_noisy_depth_noise_grows_with_square_of_depth():
    rng = np.random.default_rng(0)
    rgb = np.full((200, 200, 3), 128, np.uint8)
    errs = []
    for z in (0.5, 1.0, 2.0):
        d = np.full((200, 200), z, np.float32)
        nd = noisy_depth(d, rgb, rng)
        ok = nd > 0
        assert 0.98 < ok.mean() < 1.0
        errs.append(np.std(nd[ok] - z))
    assert errs[0] < errs[1] < errs[2]
    assert 2.5 < errs[2] / errs[1] < 5.0  # quadratic, with a small constant floor


def test_noisy_depth_drops_edges_and_dark_surfaces():
    rng = np.random.default_rng(1)
    d = np.full((100, 100), 0.5, np.float32)
    d[:, 50:] = 1.0
    rgb = np.full((100, 100, 3), 150, np.uint8)
    rgb[:20] = 5
    nd = noisy_depth(d, rgb, rng)
    assert (nd[30:, 49:51] == 0).all()  # the depth edge
    assert (nd[:20] == 0).mean() > 0.8  # dark rows
    assert (nd[30:, 10:40] > 0).mean() > 0.98


def test_stereo_depth_is_close_on_fruit(world):
    from p2ag.types import CameraIntrinsics

    cam = CameraIntrinsics.from_fov(320, 240, math.radians(58.0))  # disparities of ~25 px on the fruit
    vp = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.4)[1]
    assert world.move_camera_to(vp.T_base_cam).ok
    rr = world.render(cam, "stereo")
    assert rr.rgb_right is not None and not np.array_equal(rr.rgb, rr.rgb_right)
    on_fruit = (rr.instance_ids > 0) & (rr.depth_m > 0)
    assert on_fruit.sum() > 50
    rel = np.abs(rr.depth_m[on_fruit] - rr.depth_ideal_m[on_fruit]) / rr.depth_ideal_m[on_fruit]
    assert np.median(rel) < 0.05


def test_one_pass_ids_equal_the_segmentation_pass(world, small_camera):
    vp = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=0.4)[0]
    assert world.move_camera_to(vp.T_base_cam).ok
    world.camera.set_fov(small_camera)
    mujoco.mj_forward(world.model, world.data)
    r = world.camera.renderer(small_camera.width, small_camera.height)
    d1, ids1 = world.camera.depth_and_ids(r)
    d2, ids2 = world.camera.depth_and_ids(r, separate_passes=True)
    assert np.array_equal(d1, d2)
    assert np.array_equal(ids1, ids2) and ids1.any()


def test_camera_effects_are_seeded_and_mild():
    from p2ag.sim.sensors import camera_effects

    rgb = np.random.default_rng(0).integers(30, 220, size=(60, 80, 3)).astype(np.uint8)
    a = camera_effects(rgb, np.random.default_rng(5))
    b = camera_effects(rgb, np.random.default_rng(5))
    c = camera_effects(rgb, np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    ratio = a.astype(float).mean() / rgb.astype(float).mean()
    assert 0.7 < ratio < 1.3


def test_the_arm_may_reach_below_the_deck_only_beyond_its_front_edge(world, monkeypatch):
    """A low fruit in front of the robot: the wrist goes below the deck's height, in front of the
    mobile base, which is allowed; the same configuration over the deck is not."""
    from p2ag.decision.grasp import tool_pose
    from p2ag.sim import ik
    from p2ag.sim.build import DECK_TOP_Z, DECK_X

    site = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "grasp_site")
    T = tool_pose(np.array([0.75, 0.0, -0.25]), np.array([1.0, 0.0, 0.0]))  # horizontal approach, low
    res = world.solve_ik(T, site_id=site)
    assert res.ok
    wrist = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "wrist_3_link")
    q0 = world.arm_qpos()
    world.set_arm_qpos(res.qpos)
    mujoco.mj_kinematics(world.model, world.data)
    x, _, z = world.data.xpos[wrist]
    world.set_arm_qpos(q0)  # the world is shared by the session's tests
    assert z < DECK_TOP_Z - 0.05 and x > DECK_X[1] + ik.LINK_CLEARANCE_M
    assert ik.arm_clear(world, res.qpos)
    monkeypatch.setattr(ik, "DECK_X", (DECK_X[0], 2.0))  # a deck reaching under the plant
    assert not ik.arm_clear(world, res.qpos)
