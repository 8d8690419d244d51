"""A small RGB-D example the project draws itself: tomatoes as ray-cast spheres.

Used by the tests (exact ground truth: every fruit's centre, radius and the true surface
point on any pixel's ray) and as the built-in scene when no simulator is wanted. No photo and
no MuJoCo: each pixel's ray is intersected analytically with every sphere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from p2ag.geometry.transforms import make_transform
from p2ag.types import CameraIntrinsics, Frame

FRUIT_RGB = {
    "ripe": (200, 30, 25),
    "half_ripe": (225, 120, 40),
    "unripe": (150, 190, 60),
}

# camera optical frame -> robot base (z up): camera looks along base +x, image right = base -y
R_BASE_CAM_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Sphere:
    center_camera_m: tuple[float, float, float]
    radius_m: float
    label: str = "ripe"


def ray_sphere_depth(camera: CameraIntrinsics, sphere: Sphere) -> np.ndarray:
    """Depth (z, metres) of the first hit of each pixel's ray with the sphere; inf where it misses."""
    u = np.arange(camera.width, dtype=np.float64)
    v = np.arange(camera.height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    d = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], axis=-1)
    c = np.asarray(sphere.center_camera_m, dtype=np.float64)
    a = np.einsum("hwk,hwk->hw", d, d)
    b = d @ c
    disc = b * b - a * (c @ c - sphere.radius_m**2)
    t = np.full(uu.shape, np.inf)
    hit = disc >= 0
    t[hit] = (b[hit] - np.sqrt(disc[hit])) / a[hit]
    t[t <= 0] = np.inf
    return t


def render_spheres(
    spheres: list[Sphere],
    camera: CameraIntrinsics,
    background_depth_m: float = 1.5,
    seed: int = 0,
    T_base_cam: np.ndarray | None = None,
    name: str = "example",
) -> tuple[Frame, np.ndarray]:
    """Render the spheres over a foliage-like background.

    Returns the frame (rgb, ideal depth, camera, pose) and an int32 (H, W) id image (-1 =
    background, i = ``spheres[i]``).
    """
    rng = np.random.default_rng(seed)
    h, w = camera.height, camera.width
    # background: mottled dark foliage at a constant depth
    noise = rng.normal(0, 1, (h // 8 + 1, w // 8 + 1, 1))
    noise = np.kron(noise, np.ones((8, 8, 1)))[:h, :w]
    base = np.array([45.0, 85.0, 35.0])
    rgb = np.clip(base * (1.0 + 0.35 * noise), 0, 255)
    depth = np.full((h, w), background_depth_m, dtype=np.float64)
    ids = np.full((h, w), -1, np.int32)
    light = np.array([-0.4, -0.6, -0.7])
    light /= np.linalg.norm(light)
    u = np.arange(w, dtype=np.float64)
    v = np.arange(h, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    for i, s in enumerate(spheres):
        t = ray_sphere_depth(camera, s)
        closer = t < depth
        if not closer.any():
            continue
        depth[closer] = t[closer]
        ids[closer] = i
        p = np.stack([(uu - camera.cx) / camera.fx * t, (vv - camera.cy) / camera.fy * t, t], axis=-1)[closer]
        n = (p - np.asarray(s.center_camera_m)) / s.radius_m
        shade = np.clip(-(n @ light), 0, 1)
        colour = np.asarray(FRUIT_RGB.get(s.label, FRUIT_RGB["ripe"]), dtype=np.float64)
        rgb[closer] = colour * (0.55 + 0.45 * shade[:, None]) + 60 * (shade[:, None] ** 30)
    rgb8 = np.clip(rgb, 0, 255).astype(np.uint8)
    if T_base_cam is None:
        T_base_cam = make_transform(R_BASE_CAM_FORWARD, (0.0, 0.0, 0.8))
    frame = Frame(rgb=rgb8, camera=camera, depth_m=depth.astype(np.float32), T_base_cam=T_base_cam, name=name)
    return frame, ids


def example_scene(seed: int = 0, width: int = 640, height: int = 480) -> tuple[Frame, list[Sphere], np.ndarray]:
    """A plant-like cluster of ripe, half-ripe and green fruit 0.45-0.7 m in front of the camera."""
    rng = np.random.default_rng(seed)
    camera = CameraIntrinsics.from_fov(width, height, np.deg2rad(58.0))
    spheres: list[Sphere] = []
    labels = ["ripe", "ripe", "half_ripe", "unripe", "ripe", "half_ripe"]
    attempts = 0
    while len(spheres) < len(labels) and attempts < 500:
        attempts += 1
        z = rng.uniform(0.45, 0.7)
        r = rng.uniform(0.025, 0.04)
        x = rng.uniform(-0.22, 0.22) * z / 0.6
        y = rng.uniform(-0.15, 0.15) * z / 0.6
        c = np.array([x, y, z])
        # keep fruit apart in the image so each is seen whole enough
        if all(np.linalg.norm(c[:2] / c[2] - np.asarray(o.center_camera_m[:2]) / o.center_camera_m[2]) > 1.15 * (r / z + o.radius_m / o.center_camera_m[2]) for o in spheres):
            spheres.append(Sphere((float(x), float(y), float(z)), float(r), labels[len(spheres)]))
    frame, ids = render_spheres(spheres, camera, seed=seed)
    return frame, spheres, ids
