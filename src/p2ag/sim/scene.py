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

Rendering: shadows and reflections off; the camera pose used for rendering is the forward
kinematics of the arm, and it is the ground truth ``T_base_cam`` returned with every render.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from p2ag.errors import InputError  # noqa: E402


def _gl_fault(exc: BaseException) -> str:
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    return (f"cannot create an OpenGL context for MuJoCo (MUJOCO_GL={backend}: {type(exc).__name__}: {exc}); "
            "set MUJOCO_GL=egl (Debian packages libegl1 libgl1-mesa-dri) or MUJOCO_GL=osmesa (Debian package libosmesa6)")


try:
    import mujoco  # noqa: E402
except Exception as _exc:  # noqa: BLE001 - a missing GL library surfaces as many error types
    raise InputError(_gl_fault(_exc)) from None
from p2ag.geometry.transforms import make_transform, rot_x  # noqa: E402
from p2ag.sim.plant import PlantSpec, generate_plant  # noqa: E402
from p2ag.types import CameraIntrinsics  # noqa: E402

FLOOR_Z = -0.6
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
ARM_ACTUATORS = ARM_JOINTS
GRIPPER_JOINTS = ("finger_left", "finger_right")
GRIPPER_ACTUATORS = GRIPPER_JOINTS
GRIPPER_OPEN_M = 0.045
STEREO_BASELINE_M = 0.05
DEPTH_MODES = ("ideal", "noisy", "stereo")
# A comfortable start for the arm: camera in front of the base looking along +x.
READY_QPOS = np.array([-0.45, 0.42, 2.42, 0.29, 1.12, -3.14])
_ALT_QPOS = np.array([-0.45, 1.1, 2.28, 2.91, -1.12, 0.0])
FRUIT_GROUP = 2
# Camera offset on the tool: above the approach axis so the fingers stay out of view.
CAMERA_OFFSET_TOOL = np.array([0.0, -0.075, 0.03])


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=np.float64).reshape(9))
    return q


# ----------------------------------------------------------------------------- textures
def _noise(rng: np.random.Generator, h: int, w: int, scale: int) -> np.ndarray:
    """Smooth value noise in [0, 1]."""
    import cv2

    small = rng.random((max(h // scale, 2), max(w // scale, 2))).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def leaf_texture(rng: np.random.Generator, w: int = 128, h: int = 64) -> np.ndarray:
    """A greyscale-ish leaflet texture (multiplied by the leaflet colour): midrib, veins, mottling."""
    u = np.linspace(0, 1, w)[None, :]
    v = np.linspace(-1, 1, h)[:, None]
    t = 0.82 + 0.18 * _noise(rng, h, w, 8)
    t = t - 0.06 * _noise(rng, h, w, 3)
    midrib = np.exp(-((v / 0.05) ** 2))
    veins = np.exp(-((np.sin((u * 9 + np.abs(v) * 2.2) * math.pi) / 0.15) ** 2)) * (np.abs(v) > 0.05)
    t = t + 0.22 * midrib - 0.1 * veins
    rgb = np.stack([t * 0.95, t, t * 0.85], axis=-1)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def fruit_texture(rng: np.random.Generator, rotten: bool, w: int = 128, h: int = 64) -> np.ndarray:
    """Fruit surface texture (multiplied by the fruit colour): faint mottling; rotten fruit get
    dark brown patches."""
    t = 0.9 + 0.1 * _noise(rng, h, w, 6)
    rgb = np.stack([t, t, t], axis=-1)
    if rotten:
        blob = _noise(rng, h, w, 10) * 0.7 + 0.3 * _noise(rng, h, w, 4)
        thr = np.quantile(blob, rng.uniform(0.55, 0.75))
        patch = np.clip((blob - thr) / 0.06, 0, 1)[..., None]
        brown = np.array([0.32, 0.2, 0.1]) * rng.uniform(0.4, 1.0)
        rgb = rgb * (1 - patch) + brown * patch * (1.0 + 0.3 * rgb)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def _add_texture(spec, name: str, img: np.ndarray) -> None:
    tex = spec.add_texture()
    tex.name = name
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.width = img.shape[1]
    tex.height = img.shape[0]
    tex.nchannel = 3
    tex.data = np.ascontiguousarray(img).tobytes()


def _add_material(spec, name: str, texture: str | None = None, rgba=(1, 1, 1, 1), specular=0.2, shininess=0.3, texrepeat=(1, 1)):
    mat = spec.add_material()
    mat.name = name
    mat.rgba = rgba
    mat.specular = specular
    mat.shininess = shininess
    mat.texrepeat = texrepeat
    if texture is not None:
        textures = [""] * len(mat.textures)
        textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture
        mat.textures = textures
    return mat


# ----------------------------------------------------------------------------- leaflet meshes
@functools.lru_cache(maxsize=None)
def _leaflet_template(aspect_q: int, nx: int, ny: int):
    """Unit-length leaflet top surface (half length 1), faces and uv, for aspect = aspect_q / 100."""
    aspect = aspect_q / 100.0
    x = np.repeat(np.linspace(-0.97, 0.97, nx), ny)
    y = np.tile(np.linspace(-1.0, 1.0, ny), nx)
    half_w = aspect * np.sqrt(np.maximum(1 - x * x, 0.0)) * (1.0 - 0.25 * x)
    top = np.column_stack([x, y * half_w, 0.18 * aspect * y * y - 0.08 * x * x])
    uv = np.column_stack([(x + 1) / 2, (y + 1) / 2])
    n = len(top)
    faces = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = i * ny + j, i * ny + j + 1, (i + 1) * ny + j, (i + 1) * ny + j + 1
            faces += [(a, c, b), (b, c, d), (a + n, b + n, c + n), (b + n, d + n, c + n)]
    for i in range(nx - 1):  # close the rim
        for j in (0, ny - 1):
            a, c = i * ny + j, (i + 1) * ny + j
            faces += [(a, c, c + n), (a, c + n, a + n)] if j == 0 else [(a, c + n, c), (a, a + n, c + n)]
    return top, np.array(faces, dtype=np.int64), np.vstack([uv, uv])


def leaflet_mesh(half_length: float, aspect: float = 0.5, nx: int = 9, ny: int = 5, thickness: float = 0.0006):
    """Vertices, faces and texture coordinates of a cupped, tapered leaflet (centred, x along it;
    the aspect ratio is quantised to 0.01)."""
    top, faces, uv = _leaflet_template(int(round(aspect * 100)), nx, ny)
    top = top * half_length
    return np.vstack([top, top - np.array([0.0, 0.0, thickness])]), faces, uv


# ----------------------------------------------------------------------------- building
def _add_robot(spec) -> None:
    wb = spec.worldbody
    grey = [0.55, 0.57, 0.6, 1]
    dark = [0.15, 0.15, 0.17, 1]
    blue = [0.2, 0.35, 0.6, 1]
    # Mobile base (AMAR-like): a box platform on four wheels, static in the scene.
    amar = wb.add_body()
    amar.name = "mobile_base"
    amar.pos = [-0.15, 0.0, 0.0]
    g = amar.add_geom()
    g.name = "mobile_base_body"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [0.3, 0.25, (-FLOOR_Z - 0.1) / 2]
    g.pos = [0, 0, FLOOR_Z + 0.1 + (-FLOOR_Z - 0.1) / 2 - 0.02]
    g.rgba = blue
    g.contype = g.conaffinity = 0
    for i, (x, y) in enumerate([(0.22, 0.26), (0.22, -0.26), (-0.22, 0.26), (-0.22, -0.26)]):
        w = amar.add_geom()
        w.name = f"wheel_{i}"
        w.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        w.size = [0.08, 0.03, 0]
        w.pos = [x, y, FLOOR_Z + 0.08]
        w.quat = _quat(rot_x(math.pi / 2))
        w.rgba = dark
        w.contype = w.conaffinity = 0

    def link(parent, name, pos, quat=None, axis=(0, 0, 1), rng=(-2 * math.pi, 2 * math.pi), geoms=()):
        b = parent.add_body()
        b.name = name
        b.pos = pos
        if quat is not None:
            b.quat = quat
        b.gravcomp = 1.0
        j = b.add_joint()
        j.name = name.replace("_link", "")
        j.type = mujoco.mjtJoint.mjJNT_HINGE
        j.axis = axis
        j.range = rng
        j.damping = [2.0, 0, 0]
        j.armature = 0.05
        for gi, (gtype, size, gpos, gquat_or_fromto, rgba) in enumerate(geoms):
            g = b.add_geom()
            g.name = f"{name}_geom{gi}"
            g.type = gtype
            g.size = size
            if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE and gquat_or_fromto is not None and len(gquat_or_fromto) == 6:
                g.fromto = gquat_or_fromto
            else:
                g.pos = gpos
                if gquat_or_fromto is not None:
                    g.quat = gquat_or_fromto
            g.rgba = rgba
            g.contype = g.conaffinity = 0
            g.mass = 1.0
        return b

    CAP, CYL = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER
    base = wb.add_body()
    base.name = "arm_base"
    g = base.add_geom()
    g.name = "arm_base_geom"
    g.type = CYL
    g.size = [0.075, 0.04, 0]
    g.pos = [0, 0, 0.04]
    g.rgba = grey
    g.contype = g.conaffinity = 0
    yq = _quat(rot_x(math.pi / 2))
    sh = link(base, "shoulder_pan_link", [0, 0, 0.1625], axis=(0, 0, 1),
              geoms=[(CYL, [0.06, 0.07, 0], [0, 0, -0.03], None, grey)])
    ua = link(sh, "shoulder_lift_link", [0, 0.138, 0], axis=(0, 1, 0),
              geoms=[(CYL, [0.06, 0.06, 0], [0, 0, 0], yq, grey), (CAP, [0.05, 0, 0], None, [0, 0, 0.05, 0, 0, 0.38], grey)])
    fa = link(ua, "elbow_link", [0, -0.131, 0.425], axis=(0, 1, 0), rng=(-math.pi, math.pi),
              geoms=[(CYL, [0.05, 0.05, 0], [0, 0, 0], yq, grey), (CAP, [0.04, 0, 0], None, [0, 0, 0.05, 0, 0, 0.36], grey)])
    w1 = link(fa, "wrist_1_link", [0, 0, 0.3922], axis=(0, 1, 0),
              geoms=[(CYL, [0.045, 0.05, 0], [0, 0.09, 0], yq, dark)])
    w2 = link(w1, "wrist_2_link", [0, 0.1333, 0], axis=(0, 0, 1),
              geoms=[(CYL, [0.045, 0.045, 0], [0, 0, 0.0997], None, dark)])
    w3 = link(w2, "wrist_3_link", [0, 0, 0.0997], axis=(0, 1, 0),
              geoms=[(CYL, [0.04, 0.02, 0], [0, 0.08, 0], yq, grey)])
    tool = w3.add_body()
    tool.name = "tool"
    tool.pos = [0, 0.0996, 0]
    tool.quat = _quat(rot_x(-math.pi / 2))  # tool z along wrist_3's +y
    tool.gravcomp = 1.0
    palm = tool.add_geom()
    palm.name = "palm"
    palm.type = mujoco.mjtGeom.mjGEOM_BOX
    palm.size = [0.06, 0.02, 0.015]
    palm.pos = [0, 0, 0.015]
    palm.rgba = dark
    palm.contype = palm.conaffinity = 0
    palm.mass = 0.3
    # camera housing
    cam_box = tool.add_geom()
    cam_box.name = "camera_housing"
    cam_box.type = mujoco.mjtGeom.mjGEOM_BOX
    cam_box.size = [0.045, 0.012, 0.012]
    cam_box.pos = CAMERA_OFFSET_TOOL - np.array([-STEREO_BASELINE_M / 2, 0, 0.014])
    cam_box.rgba = [0.1, 0.1, 0.1, 1]
    cam_box.contype = cam_box.conaffinity = 0
    cam_box.mass = 0.1
    for side, sign in (("left", 1.0), ("right", -1.0)):
        f = tool.add_body()
        f.name = f"finger_{side}_link"
        f.pos = [sign * 0.012, 0, 0.03]
        f.gravcomp = 1.0
        j = f.add_joint()
        j.name = f"finger_{side}"
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [sign, 0, 0]
        j.range = [0, GRIPPER_OPEN_M]
        j.damping = [5.0, 0, 0]
        pad = f.add_geom()
        pad.name = f"finger_{side}_pad"
        pad.type = mujoco.mjtGeom.mjGEOM_BOX
        pad.size = [0.006, 0.012, 0.035]
        pad.pos = [sign * 0.006, 0, 0.035]
        pad.rgba = [0.3, 0.3, 0.32, 1]
        pad.contype = 1
        pad.conaffinity = 2
        pad.friction = [1.5, 0.02, 0.002]
        pad.condim = 4
        pad.mass = 0.05
        a = spec.add_actuator()
        a.name = f"finger_{side}"
        a.target = f"finger_{side}"
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=300.0)
        a.ctrlrange = [0, GRIPPER_OPEN_M]
        a.ctrllimited = 1
        a.forcerange = [-40, 40]
        a.forcelimited = 1
    s = tool.add_site()
    s.name = "grasp_site"
    s.pos = [0, 0, 0.085]
    cv = tool.add_site()
    cv.name = "camera_cv"
    cv.pos = CAMERA_OFFSET_TOOL
    for name, dx in (("wrist_cam", 0.0), ("wrist_cam_right", STEREO_BASELINE_M)):
        c = tool.add_camera()
        c.name = name
        c.pos = CAMERA_OFFSET_TOOL + np.array([dx, 0, 0])
        c.quat = _quat(rot_x(math.pi))  # MuJoCo camera looks along -z, y up: R_mj = R_cv diag(1,-1,-1)
        c.fovy = 58.0
    for jn in ARM_JOINTS:
        a = spec.add_actuator()
        a.name = jn
        a.target = jn
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_position(kp=4000.0, kv=200.0)
        a.forcerange = [-400, 400]
        a.forcelimited = 1


def _add_greenhouse(spec, rng: np.random.Generator, plant: PlantSpec, neighbours: bool) -> None:
    wb = spec.worldbody
    # floor: soil / concrete path with a mottled texture
    # floor: white plastic mulch (as in most Laboro photos) or bare soil
    mulch = rng.random() < 0.65
    if mulch:
        floor_img = (0.85 + 0.15 * _noise(rng, 256, 256, 6))[..., None] * np.ones(3)
        floor_rgba, floor_spec = [0.86, 0.88, 0.86, 1], 0.3
    else:
        floor_img = _noise(rng, 256, 256, 16)[..., None] * 0.35 + 0.65
        floor_img = floor_img * np.array([1.0, 0.9, 0.75]) * rng.uniform(0.7, 1.0)
        floor_rgba, floor_spec = [0.55, 0.5, 0.45, 1], 0.05
    _add_texture(spec, "floor_tex", (np.clip(floor_img, 0, 1) * 255).astype(np.uint8))
    _add_material(spec, "floor_mat", "floor_tex", rgba=floor_rgba, specular=floor_spec, shininess=0.1, texrepeat=(8, 8))
    g = wb.add_geom()
    g.name = "floor"
    g.type = mujoco.mjtGeom.mjGEOM_PLANE
    g.size = [8, 8, 0.1]
    g.pos = [0, 0, FLOOR_Z]
    g.material = "floor_mat"
    g.contype = g.conaffinity = 0
    # plastic / glass wall behind the row, and the roof
    wall_v = rng.uniform(0.8, 1.0)
    tint = np.array([wall_v, wall_v, wall_v * rng.uniform(0.92, 1.05), 1.0])
    # plastic film: brighter towards the top, faint seams and haze
    hh, ww = 128, 256
    grad = np.linspace(1.0, rng.uniform(0.6, 0.8), hh)[:, None] * np.ones((1, ww))
    film = grad * (0.92 + 0.08 * _noise(rng, hh, ww, 12))
    film[:, ::64] *= 0.8
    _add_texture(spec, "wall_tex", (np.clip(np.stack([film] * 3, -1), 0, 1) * 255).astype(np.uint8))
    _add_material(spec, "wall_mat", "wall_tex", rgba=tint, specular=0.1, shininess=0.1, texrepeat=(4, 1))
    for name, pos, size in (("wall_back", [3.2, 0, 1.0], [0.02, 8, 3]), ("wall_behind_robot", [-3.2, 0, 1.0], [0.02, 8, 3]),
                            ("roof", [0, 0, 3.2], [8, 8, 0.02]), ("wall_end_left", [0, 8, 1.0], [3.3, 0.02, 3]),
                            ("wall_end_right", [0, -8, 1.0], [3.3, 0.02, 3])):
        g = wb.add_geom()
        g.name = name
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.pos = pos
        g.size = size
        g.material = "wall_mat"
        g.contype = g.conaffinity = 0
    # greenhouse frame posts and heating pipes along the row
    for i, y in enumerate(np.arange(-4, 4.01, 2.0)):
        g = wb.add_geom()
        g.name = f"post_{i}"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.pos = [3.1, y, 1.0]
        g.size = [0.03, 0.03, 2.2]
        g.rgba = [0.75, 0.77, 0.8, 1]
        g.contype = g.conaffinity = 0
    for i, dx in enumerate((-0.25, 0.25)):
        g = wb.add_geom()
        g.name = f"pipe_{i}"
        g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        g.pos = [plant.base_m[0] + dx, 0, FLOOR_Z + 0.12]
        g.size = [0.025, 8, 0]
        g.quat = _quat(rot_x(math.pi / 2))
        g.rgba = [0.8, 0.8, 0.82, 1]
        g.contype = g.conaffinity = 0
    # rock-wool slab under the row
    g = wb.add_geom()
    g.name = "slab"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.pos = [plant.base_m[0], 0, FLOOR_Z + 0.05]
    g.size = [0.1, 8, 0.05]
    g.rgba = [0.9, 0.9, 0.88, 1]
    g.contype = g.conaffinity = 0
    if neighbours:
        # plants in the same row (left and right) and in the next row behind: leaves and stems
        # only, so that every fruit in the images has ground truth
        k = 0
        for dx, dys in ((0.0, (-0.5, 0.5, -1.0, 1.0)), (1.6, (-0.75, -0.25, 0.25, 0.75))):
            for dy in dys:
                nb = generate_plant(int(rng.integers(0, 2**31)), base_m=plant.base_m + np.array([dx, dy + rng.normal(0, 0.04), 0]),
                                    n_trusses=(0, 0), towards_robot_deg=180.0)
                body = wb.add_body()
                body.name = f"neighbour_{k}"
                _add_plant_geometry(spec, body, nb, f"nb{k}_", n_leaf_textures=3, with_trusses=False, leaflet_grid=(5, 3))
                k += 1


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def tube_mesh(points: np.ndarray, radius: float | np.ndarray, sides: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """An open tube (vertices, faces) along a polyline: rings of ``sides`` vertices."""
    P = np.asarray(points, dtype=np.float64)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(P),))
    verts = []
    ref = np.array([0.0, 0.0, 1.0])
    for i in range(len(P)):
        t = P[min(i + 1, len(P) - 1)] - P[max(i - 1, 0)]
        t /= np.linalg.norm(t) + 1e-12
        if abs(t @ ref) > 0.9:
            ref = np.array([1.0, 0.0, 0.0])
        u = _cross3(t, ref)
        u /= np.linalg.norm(u)
        v = _cross3(t, u)
        for k in range(sides):
            a = 2 * math.pi * k / sides
            verts.append(P[i] + r[i] * (math.cos(a) * u + math.sin(a) * v))
    faces = []
    for i in range(len(P) - 1):
        for k in range(sides):
            a0, a1 = i * sides + k, i * sides + (k + 1) % sides
            b0, b1 = a0 + sides, a1 + sides
            faces += [(a0, a1, b1), (a0, b1, b0)]
    return np.array(verts), np.array(faces, dtype=np.int64)


class _MeshBuilder:
    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.n = 0

    def add(self, v: np.ndarray, f: np.ndarray, uv: np.ndarray | None = None) -> None:
        self.v.append(np.asarray(v, float))
        self.f.append(np.asarray(f, np.int64) + self.n)
        self.uv.append(np.zeros((len(v), 2)) if uv is None else np.asarray(uv, float))
        self.n += len(v)

    def to_spec(self, spec, name: str, with_uv: bool) -> bool:
        if not self.v:
            return False
        m = spec.add_mesh()
        m.name = name
        m.uservert = np.vstack(self.v).reshape(-1).tolist()
        m.userface = np.vstack(self.f).reshape(-1).tolist()
        if with_uv:
            m.usertexcoord = np.vstack(self.uv).reshape(-1).tolist()
        m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        m.maxhullvert = 16
        return True


def calyx_mesh(radii: np.ndarray) -> "_MeshBuilder":
    """Five sepals lying on the top of an ellipsoid fruit (fruit frame) and a short stalk."""
    rx, ry, rz = (float(x) for x in radii)
    rxy = 0.5 * (rx + ry)
    b = _MeshBuilder()
    for k in range(5):
        a = 2 * math.pi * k / 5 + 0.3
        polar = 0.3
        dirn = np.array([math.sin(polar) * math.cos(a), math.sin(polar) * math.sin(a), math.cos(polar)])
        p = dirn * np.array([rx, ry, rz])
        n = p / np.array([rx, ry, rz]) ** 2  # surface normal of the ellipsoid
        n /= np.linalg.norm(n)
        out = np.array([math.cos(a), math.sin(a), 0.0])
        x = out - (out @ n) * n
        x /= np.linalg.norm(x)
        y = np.cross(n, x)
        v, f, _ = leaflet_mesh(0.3 * rxy, aspect=0.3, nx=5, ny=3, thickness=0.0004)
        v[:, 2] = -np.abs(v[:, 2]) * 0.5  # follow the fruit's curvature a little
        b.add(v @ np.column_stack([x, y, n]).T + p + n * 0.0006, f)
    b.add(*tube_mesh(np.array([[0, 0, rz - 0.001], [0, 0, rz + 0.004 + 0.05 * rxy]]), 0.1 * rxy + 0.0008, sides=6))
    return b


def _add_static_mesh_geom(body, name: str, mesh: str, rgba, material: str | None = None) -> None:
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_MESH
    g.meshname = mesh
    g.rgba = rgba
    if material:
        g.material = material
    g.contype = g.conaffinity = 0
    g.mass = 0.01


def _add_plant_geometry(spec, body, plant: PlantSpec, prefix: str, n_leaf_textures: int, with_trusses: bool,
                        leaflet_grid: tuple[int, int] = (9, 5)) -> None:
    """Stem, rachises, peduncles and pedicels as one tube mesh; the leaflets as one textured mesh
    per leaf texture (a few geoms per plant keep the software renderer fast)."""
    stems = _MeshBuilder()
    stems.add(*tube_mesh(plant.stem_base_m, plant.stem_radius_m, sides=8))
    top = plant.stem_base_m[-1]
    stems.add(*tube_mesh(np.array([top, top + np.array([0, 0, 3.0 - top[2]])]), 0.0012, sides=4))  # twine to the wire
    for leaf in plant.leaves:
        stems.add(*tube_mesh(leaf.rachis_base_m, np.linspace(0.003, 0.0015, len(leaf.rachis_base_m))))
    if with_trusses:
        for t in plant.trusses:
            stems.add(*tube_mesh(t.peduncle_base_m, np.linspace(0.0028, 0.0018, len(t.peduncle_base_m))))
        for f in plant.fruits:
            stems.add(*tube_mesh(np.array([f.attach_base_m, f.top_base_m + f.R_base_fruit[:, 2] * 0.003]), 0.0014, sides=5))
    stems.to_spec(spec, f"{prefix}stems_mesh", with_uv=False)
    _add_static_mesh_geom(body, f"{prefix}stems", f"{prefix}stems_mesh", plant.stem_rgba)
    builders = [_MeshBuilder() for _ in range(n_leaf_textures)]
    for leaf in plant.leaves:
        for lf in leaf.leaflets:
            v, f, uv = leaflet_mesh(float(lf.radii_m[0]), aspect=float(lf.radii_m[1] / lf.radii_m[0]), nx=leaflet_grid[0], ny=leaflet_grid[1])
            v = v @ lf.R_base_leaflet.T + lf.center_base_m
            builders[lf.texture % n_leaf_textures].add(v, f, uv)
    for k, bld in enumerate(builders):
        if bld.to_spec(spec, f"{prefix}leaves{k}_mesh", with_uv=True):
            _add_static_mesh_geom(body, f"{prefix}leaves{k}", f"{prefix}leaves{k}_mesh", plant.leaf_rgba, f"leaf_mat{k}")


def _add_plant(spec, plant: PlantSpec) -> None:
    wb = spec.worldbody
    body = wb.add_body()
    body.name = "plant"
    _add_plant_geometry(spec, body, plant, "", n_leaf_textures=3, with_trusses=True)
    for f in plant.fruits:
        fb = wb.add_body()
        fb.name = f"fruit_{f.id}"
        fb.pos = f.center_base_m
        fb.quat = _quat(f.R_base_fruit)
        fj = fb.add_freejoint()
        fj.name = f"fruit_{f.id}_free"
        mat = f"fruit_mat_{f.id}"
        _add_material(spec, mat, "fruit_tex_rotten%d" % (f.id % 3) if f.texture == "rotten" else "fruit_tex_smooth%d" % (f.id % 2),
                      rgba=f.rgba, specular=f.specular, shininess=f.shininess)
        g = fb.add_geom()
        g.name = f"fruit_{f.id}"
        g.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
        g.size = f.radii_m
        g.material = mat
        g.group = FRUIT_GROUP
        g.contype = 2
        g.conaffinity = 1
        g.friction = [1.2, 0.02, 0.002]
        g.condim = 4
        g.density = 1000.0
        # calyx: five sepals lying on top of the fruit and a short stalk, one mesh
        calyx = calyx_mesh(f.radii_m)
        calyx.to_spec(spec, f"fruit_{f.id}_calyx_mesh", with_uv=False)
        cg = fb.add_geom()
        cg.name = f"fruit_{f.id}_calyx"
        cg.type = mujoco.mjtGeom.mjGEOM_MESH
        cg.meshname = f"fruit_{f.id}_calyx_mesh"
        cg.rgba = f.calyx_rgba
        cg.contype = cg.conaffinity = 0
        cg.mass = 1e-3
        eq = spec.add_equality()
        eq.name = f"fruit_{f.id}_weld"
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = f"fruit_{f.id}"
        eq.name2 = "plant"
        eq.active = True
        data = np.zeros(len(eq.data))
        data[0:3] = f.attach_base_m  # anchor (in body2 = plant, i.e. base coordinates): the pedicel's joint
        data[10] = 1.0  # relative pose from the initial pose (relquat 0), torquescale 1
        eq.data = data
        eq.solref = [0.005, 1.0]


#: Light colours of ``light_colours=True`` (``p2ag simulate --light-colours``): per-channel gains on
#: every light of the scene (sun, sky fill, headlight ambient). The LED ones are the magenta / pink
#: of red+blue grow lights; each gain set is jittered and scaled by a random intensity per plant.
LIGHT_COLOURS: dict[str, tuple[float, float, float]] = {
    "white": (1.0, 1.0, 1.0),
    "warm": (1.0, 0.8, 0.55),
    "cool": (0.8, 0.92, 1.0),
    "led_magenta": (1.0, 0.35, 0.95),
    "led_pink": (1.0, 0.6, 0.8),
}


def draw_light_colour(scene_seed: int) -> tuple[str, np.ndarray, float]:
    """The light colour of a scene under ``light_colours``: (name, RGB gains, intensity), from its
    own stream of ``scene_seed`` (so the scene's other draws stay as without the option)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(scene_seed), 0x11647]))
    names = list(LIGHT_COLOURS)
    name = names[int(rng.choice(len(names), p=[0.2, 0.15, 0.15, 0.3, 0.2]))]
    gains = np.asarray(LIGHT_COLOURS[name]) * rng.uniform(0.9, 1.1, 3)
    gains = gains / gains.max()
    return name, gains, float(rng.uniform(0.55, 1.4))


def _add_lights(spec, rng: np.random.Generator, colour_of: tuple[str, np.ndarray, float] | None = None) -> dict:
    """Sun through the roof (direction, colour and strength vary), plus sky fill and headlight;
    ``colour_of`` (from :func:`draw_light_colour`) tints and scales all of them."""
    az = rng.uniform(0, 2 * math.pi)
    el = rng.uniform(math.radians(35), math.radians(80))
    d = -np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    strength = rng.uniform(0.5, 0.95)
    warmth = rng.uniform(-0.08, 0.1)
    colour = np.clip(strength * np.array([1.0 + warmth, 1.0, 1.0 - warmth]), 0, 1)
    sun = spec.worldbody.add_light()
    sun.name = "sun"
    sun.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    sun.dir = d
    sun.pos = -3 * d
    sun.diffuse = colour
    sun.specular = colour * 0.6
    sun.ambient = [0, 0, 0]
    sun.castshadow = False
    fill = spec.worldbody.add_light()
    fill.name = "sky_fill"
    fill.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    fill.dir = [0.6, rng.uniform(-0.3, 0.3), -0.5]
    fill.pos = [-2, 0, 2]
    f = rng.uniform(0.2, 0.4)
    fill.diffuse = [f * 0.95, f, f * 1.05]
    fill.specular = [0.05, 0.05, 0.05]
    fill.castshadow = False
    amb = rng.uniform(0.32, 0.5)
    spec.visual.headlight.ambient = [amb, amb, amb * rng.uniform(0.95, 1.05)]
    spec.visual.headlight.diffuse = [0.12, 0.12, 0.12]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    out = {"sun_dir": d.tolist(), "sun_rgb": colour.tolist(), "ambient": amb, "fill": f}
    if colour_of is not None:
        name, gains, intensity = colour_of
        g = np.asarray(gains, float) * intensity
        sun.diffuse = np.clip(colour * g, 0, 1)
        sun.specular = np.clip(colour * g * 0.6, 0, 1)
        fill.diffuse = np.clip(np.array([f * 0.95, f, f * 1.05]) * g, 0, 1)
        spec.visual.headlight.ambient = np.clip(np.asarray(spec.visual.headlight.ambient) * g, 0, 1)
        spec.visual.headlight.diffuse = np.clip(0.12 * g, 0, 1)
        out.update({"light_colour": name, "light_gains": [float(x) for x in gains], "light_intensity": intensity})
    return out


def build_spec(plant: PlantSpec, scene_seed: int, neighbours: bool = True, max_size: tuple[int, int] = (1280, 960),
               light_colours: bool = False) -> tuple["mujoco.MjSpec", dict]:
    """The MjSpec of greenhouse + robot + plant; ``scene_seed`` draws light and background;
    ``light_colours`` also draws a coloured light (white, warm, cool, LED magenta / pink) and intensity."""
    rng = np.random.default_rng(np.random.SeedSequence([int(scene_seed), 0x5CE7E]))
    spec = mujoco.MjSpec()
    spec.modelname = f"greenhouse_plant_{plant.seed}"
    spec.compiler.degree = False  # radians everywhere (joint ranges)
    spec.option.timestep = 0.002
    spec.visual.global_.offwidth = int(max_size[0])
    spec.visual.global_.offheight = int(max_size[1])
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.quality.numslices = 32
    spec.visual.quality.numstacks = 20
    spec.visual.map.znear = 0.005
    spec.visual.map.zfar = 40.0
    spec.stat.extent = 2.0
    spec.stat.center = [0.5, 0, 0]
    for i in range(3):
        _add_texture(spec, f"leaf_tex{i}", leaf_texture(rng))
        _add_material(spec, f"leaf_mat{i}", f"leaf_tex{i}", specular=0.25, shininess=0.35)
    for i in range(2):
        _add_texture(spec, f"fruit_tex_smooth{i}", fruit_texture(rng, rotten=False))
    for i in range(3):
        _add_texture(spec, f"fruit_tex_rotten{i}", fruit_texture(rng, rotten=True))
    lights = _add_lights(spec, rng, draw_light_colour(scene_seed) if light_colours else None)
    _add_greenhouse(spec, rng, plant, neighbours)
    _add_robot(spec)
    _add_plant(spec, plant)
    return spec, lights


# ----------------------------------------------------------------------------- results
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


@dataclass
class RenderResult:
    """One rendered view. ``instance_ids`` holds the fruit id per pixel (0 = none)."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, 0 = no reading
    instance_ids: np.ndarray  # (H, W) uint16
    T_base_cam: np.ndarray  # (4, 4)
    camera: CameraIntrinsics
    depth_mode: str
    depth_ideal_m: np.ndarray | None = None  # the ideal depth (always rendered)
    rgb_right: np.ndarray | None = None  # stereo partner image (stereo mode)


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (base frame) that rotates R onto R_target."""
    E = R_target @ R.T
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, E.reshape(9))
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


class GLContextError(InputError):
    pass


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
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._scene_option = mujoco.MjvOption()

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
        """Kinematic mode: each finger ``opening_m`` out from the centre (0 = closed)."""
        o = float(np.clip(opening_m, 0.0, GRIPPER_OPEN_M))
        self.data.qpos[self.gripper_qpos_adr] = o
        self.data.ctrl[self.gripper_actuator_ids] = o
        mujoco.mj_forward(self.model, self.data)

    def detach_fruit(self, fruit_id: int) -> None:
        """Switch off the weld that holds fruit ``fruit_id`` to its peduncle."""
        self.data.eq_active[self.fruit_weld_id[fruit_id]] = 0

    def site_pose(self, site_id: int) -> np.ndarray:
        return make_transform(self.data.site_xmat[site_id].reshape(3, 3), self.data.site_xpos[site_id])

    def camera_pose(self) -> np.ndarray:
        """``T_base_cam`` of the wrist camera (OpenCV optical frame) from forward kinematics."""
        return self.site_pose(self.camera_site_id)

    def solve_ik(self, T_target: np.ndarray, site_id: int | None = None, q_start: np.ndarray | None = None,
                 tol_pos: float = 5e-4, tol_rot: float = math.radians(0.3), max_iter: int = 150, restarts: int = 6,
                 damping: float = 0.03) -> IKResult:
        """Damped least squares on MuJoCo's site Jacobian, with deterministic restarts.

        Does not leave the arm at the solution: it restores the arm's current pose (use
        :meth:`move_camera_to` to move). Joint limits are respected by clamping.
        """
        site_id = self.camera_site_id if site_id is None else site_id
        T_target = np.asarray(T_target, dtype=np.float64)
        q_saved = self.arm_qpos()
        starts = [q_saved if q_start is None else np.asarray(q_start, float), READY_QPOS, _ALT_QPOS]
        rs = np.random.default_rng(1234)
        for _ in range(restarts):
            starts.append(READY_QPOS + rs.uniform(-1.0, 1.0, 6))
        jacp = np.zeros((3, self.model.nv))
        jacr = np.zeros((3, self.model.nv))
        best: IKResult | None = None
        d = self.data
        for qi in starts:
            q = np.clip(np.array(qi, dtype=np.float64), self.arm_range[:, 0], self.arm_range[:, 1])
            it = 0
            for it in range(max_iter):
                d.qpos[self.arm_qpos_adr] = q
                mujoco.mj_kinematics(self.model, d)
                mujoco.mj_comPos(self.model, d)
                e_p = T_target[:3, 3] - d.site_xpos[site_id]
                e_r = rotation_error(T_target[:3, :3], d.site_xmat[site_id].reshape(3, 3))
                if np.linalg.norm(e_p) < tol_pos * 0.2 and np.linalg.norm(e_r) < tol_rot * 0.2:
                    break
                mujoco.mj_jacSite(self.model, d, jacp, jacr, site_id)
                J = np.vstack([jacp[:, self.arm_dof_adr], jacr[:, self.arm_dof_adr] * 0.3])
                e = np.concatenate([e_p, e_r * 0.3])
                lam = damping**2 + 0.0
                dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
                n = np.linalg.norm(dq)
                if n > 0.4:
                    dq *= 0.4 / n
                q = np.clip(q + dq, self.arm_range[:, 0], self.arm_range[:, 1])
            d.qpos[self.arm_qpos_adr] = q
            mujoco.mj_kinematics(self.model, d)
            T = self.site_pose(site_id)
            ep = float(np.linalg.norm(T_target[:3, 3] - T[:3, 3]))
            er = float(np.linalg.norm(rotation_error(T_target[:3, :3], T[:3, :3])))
            res = IKResult(ep < tol_pos and er < tol_rot, ep, er, T, q.copy(), it + 1)
            if best is None or (res.ok and not best.ok) or (res.ok == best.ok and ep + 0.1 * er < best.position_error_m + 0.1 * best.rotation_error_rad):
                best = res
            if res.ok and self._arm_clear(q):
                best = res
                break
        self.set_arm_qpos(q_saved)
        assert best is not None
        return best

    def _arm_clear(self, q: np.ndarray) -> bool:
        """The elbow and wrist stay above the mobile base's deck and the floor."""
        self.data.qpos[self.arm_qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        for name in ("elbow_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"):
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
            if self.data.xpos[bid][2] < -0.05:
                return False
        return True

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
    def renderer(self, width: int, height: int) -> "mujoco.Renderer":
        key = (int(width), int(height))
        if key not in self._renderers:
            try:
                r = mujoco.Renderer(self.model, height=key[1], width=key[0])
            except Exception as exc:  # noqa: BLE001 - GL failures come in many types
                raise GLContextError(_gl_fault(exc)) from None
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            self._renderers[key] = r
        return self._renderers[key]

    def _set_fov(self, camera: CameraIntrinsics) -> None:
        if abs(camera.fx - camera.fy) > 1e-6 * camera.fx or abs(camera.cx - (camera.width - 1) / 2) > 1e-6 or abs(camera.cy - (camera.height - 1) / 2) > 1e-6:
            raise ValueError("the simulator renders square pixels with a centred principal point: use CameraIntrinsics.from_fov")
        fovy = math.degrees(2 * math.atan(0.5 * camera.height / camera.fy))
        self.model.cam_fovy[self.camera_id] = fovy
        self.model.cam_fovy[self.camera_right_id] = fovy

    def _render_pass(self, r, cam_id: int, kind: str) -> np.ndarray:
        if kind == "depth":
            r.enable_depth_rendering()
        elif kind == "seg":
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=cam_id, scene_option=self._scene_option)
            return r.render()
        finally:
            if kind == "depth":
                r.disable_depth_rendering()
            elif kind == "seg":
                r.disable_segmentation_rendering()

    def _ids_from_seg(self, seg: np.ndarray) -> np.ndarray:
        gid = seg[..., 0]
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (gid >= 0)
        return np.where(is_geom, self.geom_fruit_id[np.clip(gid, 0, self.model.ngeom)], 0).astype(np.uint16)

    def _render_depth_and_ids(self, r, separate_passes: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Ideal depth (m, 0 = none) and fruit ids per pixel. MuJoCo renders depth with the
        segmentation colours on, so both come from one pass: the depth through the Renderer, the
        id colours read back from the same framebuffer (``separate_passes`` renders twice, the
        plain public-API way, which gives the same ids)."""
        far = 0.95 * self.model.vis.map.zfar * self.model.stat.extent
        one_pass = not separate_passes and hasattr(r, "_rect") and hasattr(r, "_mjr_context")
        r.enable_depth_rendering()
        try:
            r.update_scene(self.data, camera=self.camera_id, scene_option=self._scene_option)
            depth = r.render().astype(np.float32)
            if one_pass:
                buf = np.empty((r.height, r.width, 3), dtype=np.uint8)
                mujoco.mjr_readPixels(buf, None, r._rect, r._mjr_context)
                buf = np.flipud(buf)
                segimage = buf[..., 0].astype(np.int64) + (buf[..., 1].astype(np.int64) << 8) + (buf[..., 2].astype(np.int64) << 16)
                lut = np.zeros(r.scene.ngeom + 2, dtype=np.uint16)
                for g in r.scene.geoms[: r.scene.ngeom]:
                    if g.segid != -1 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM) and 0 <= g.objid < self.model.ngeom:
                        lut[g.segid + 1] = self.geom_fruit_id[g.objid]
                ids = lut[np.clip(segimage, 0, lut.size - 1)]
        finally:
            r.disable_depth_rendering()
        if not one_pass:
            ids = self._ids_from_seg(self._render_pass(r, self.camera_id, "seg"))
        depth[~np.isfinite(depth) | (depth > far)] = 0.0
        return depth, ids

    def render(self, camera: CameraIntrinsics, depth_mode: str = "ideal", rng: np.random.Generator | None = None,
               camera_effects: bool = False) -> RenderResult:
        """RGB, depth (``ideal`` | ``noisy`` | ``stereo``) and fruit ids from the wrist camera.

        ``rng`` drives the sensor noise (noisy depth, camera effects); ``camera_effects`` adds
        exposure / white-balance error, occasional blur and sensor noise to the RGB image(s)
        (:func:`p2ag.sim.sensors.camera_effects`), before stereo matching.
        """
        from p2ag.sim.sensors import camera_effects as apply_camera_effects
        from p2ag.sim.sensors import noisy_depth, stereo_depth

        if depth_mode not in DEPTH_MODES:
            raise ValueError(f"depth mode must be one of {DEPTH_MODES}, got {depth_mode!r}")
        self._set_fov(camera)
        mujoco.mj_forward(self.model, self.data)
        r = self.renderer(camera.width, camera.height)
        rgb = self._render_pass(r, self.camera_id, "rgb").copy()
        depth, ids = self._render_depth_and_ids(r)
        rgb_right = None
        if rng is None:
            rng = np.random.default_rng(0)
        if camera_effects:
            rgb = apply_camera_effects(rgb, rng)
        if depth_mode == "ideal":
            out_depth = depth
        elif depth_mode == "noisy":
            out_depth = noisy_depth(depth, rgb, rng)
        else:
            rgb_right = self._render_pass(r, self.camera_right_id, "rgb").copy()
            if camera_effects:
                rgb_right = apply_camera_effects(rgb_right, rng)
            out_depth = stereo_depth(rgb, rgb_right, camera.fx, STEREO_BASELINE_M)
        return RenderResult(rgb, out_depth, ids, self.camera_pose(), camera, depth_mode, depth, rgb_right)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
