"""Meshes and textures of the greenhouse scene: procedural leaf and fruit textures, leaflet,
tube and calyx meshes, and the helpers that add them to an ``mujoco.MjSpec``."""

from __future__ import annotations

import functools
import math

import numpy as np

from p2ag.sim.gl import mujoco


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


