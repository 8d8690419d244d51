"""Building the MuJoCo model in code (``mujoco.MjSpec``): the robot, the greenhouse, the plant,
the lights, and the physics settings of the world.

This module is the one owner of the physics settings (integrator, contact softness of the
finger pads and the fruit, the gripper's force actuators): :func:`build_spec` writes them into
the spec, so every :class:`~p2ag.sim.scene.SimWorld` has them from the start.
"""

from __future__ import annotations

import math

import numpy as np

from p2ag.choices import DEPTH_MODES
from p2ag.geometry.transforms import rot_x
from p2ag.sim.assets import (_add_material, _noise, _add_static_mesh_geom, _add_texture, _MeshBuilder, _quat, calyx_mesh,
                             fruit_texture, leaf_texture, leaflet_mesh, tube_mesh)
from p2ag.sim.gl import mujoco
from p2ag.sim.plant import PlantSpec, generate_plant
from p2ag.sim.ripening import fruit_surface

FLOOR_Z = -0.6
#: The mobile base's box in the base frame: x, y extent and the height of its deck (top face).
DECK_X = (-0.45, 0.15)
DECK_HALF_Y = 0.25
DECK_TOP_Z = -0.02
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
ARM_ACTUATORS = ARM_JOINTS
GRIPPER_JOINTS = ("finger_left", "finger_right")
GRIPPER_ACTUATORS = GRIPPER_JOINTS
GRIPPER_OPEN_M = 0.045
STEREO_BASELINE_M = 0.05
# Firm finger-fruit contacts: the default soft contact lets a light fruit sink 12 mm into the
# pads and creep out of the grip. The physics settings live here only (integrator and no-slip
# in build_spec; the fingers are force actuators, ctrl in newtons).
FIRM_SOLREF = [0.004, 1.0]
FIRM_SOLIMP = [0.95, 0.99, 0.001, 0.5, 2.0]
# A comfortable start for the arm: camera in front of the base looking along +x.
READY_QPOS = np.array([-0.45, 0.42, 2.42, 0.29, 1.12, -3.14])
_ALT_QPOS = np.array([-0.45, 1.1, 2.28, 2.91, -1.12, 0.0])
FRUIT_GROUP = 2
# Camera offset on the tool: above the approach axis so the fingers stay out of view.
CAMERA_OFFSET_TOOL = np.array([0.0, -0.075, 0.03])
#: The grasp site (between the finger pads) in the tool frame; it has the tool's axes, as the camera does.
GRASP_SITE_TOOL = np.array([0.0, 0.0, 0.085])


# ----------------------------------------------------------------------------- building
def _add_robot(spec) -> None:
    wb = spec.worldbody
    grey = [0.55, 0.57, 0.6, 1]
    dark = [0.15, 0.15, 0.17, 1]
    blue = [0.2, 0.35, 0.6, 1]
    # Mobile base (AMAR-like): a box platform on four wheels, static in the scene.
    amar = wb.add_body()
    amar.name = "mobile_base"
    amar.pos = [0.5 * (DECK_X[0] + DECK_X[1]), 0.0, 0.0]
    g = amar.add_geom()
    g.name = "mobile_base_body"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [0.5 * (DECK_X[1] - DECK_X[0]), DECK_HALF_Y, (DECK_TOP_Z - FLOOR_Z - 0.08) / 2]
    g.pos = [0, 0, FLOOR_Z + 0.08 + (DECK_TOP_Z - FLOOR_Z - 0.08) / 2]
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
        pad.solref, pad.solimp = FIRM_SOLREF, FIRM_SOLIMP
        a = spec.add_actuator()
        a.name = f"finger_{side}"
        a.target = f"finger_{side}"
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_motor()  # force along the opening direction, newtons (see _PHYSICS)
        a.ctrlrange = [-40.0, 40.0]
        a.ctrllimited = 1
        a.forcerange = [-40, 40]
        a.forcelimited = 1
    s = tool.add_site()
    s.name = "grasp_site"
    s.pos = GRASP_SITE_TOOL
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
                                    n_trusses=(0, 0), towards_robot_deg=180.0, foliage=plant.foliage)
                body = wb.add_body()
                body.name = f"neighbour_{k}"
                _add_plant_geometry(spec, body, nb, f"nb{k}_", n_leaf_textures=3, with_trusses=False, leaflet_grid=(5, 3))
                k += 1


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
        if f.colour is not None:  # its own painted surface (p2ag.sim.ripening), under a white material
            _add_texture(spec, f"fruit_tex_{f.id}", fruit_surface(f.colour, f.radii_m)[0])
            _add_material(spec, mat, f"fruit_tex_{f.id}", rgba=(1, 1, 1, 1), specular=f.specular, shininess=f.shininess)
        else:  # a uniform albedo times a shared mottled texture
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
        g.solref, g.solimp = FIRM_SOLREF, FIRM_SOLIMP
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
    # the arm's stiff position servos (kp 4000, kv 200) on light links are unstable under
    # explicit Euler at 2 ms: integrate damping implicitly; a few no-slip iterations keep a
    # light fruit from creeping out of the grip
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.noslip_iterations = 4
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


