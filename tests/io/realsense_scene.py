"""A short RealSense recording of a known scene, made with a software device (no camera needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from p2ag.geometry.transforms import invert_transform, make_transform, rot_z
from p2ag.synthetic import Sphere, render_spheres
from p2ag.types import CameraIntrinsics

COLOUR = CameraIntrinsics.from_fov(320, 240, math.radians(42.0))  # a D435's colour field of view
DEPTH = CameraIntrinsics.from_fov(256, 192, math.radians(58.0))  # its depth: wider, fewer pixels
# depth -> colour: a 15 mm baseline and a small roll (z unchanged, so both alignments write the same z)
T_COLOUR_DEPTH = make_transform(rot_z(0.02), (-0.015, 0.0, 0.0))
SPHERES = [Sphere((-0.07, -0.03, 0.45), 0.03, "ripe"), Sphere((0.06, 0.04, 0.5), 0.035, "half_ripe"),
           Sphere((0.01, -0.05, 0.55), 0.03, "ripe")]


def scene_frames(n: int, drift_m: float = 0.002):
    """(rgb, depth in the depth camera) per frame; the fruit drift a little along x from frame to frame.
    Also returns the spheres of each frame (colour-camera frame): the truth."""
    T_depth_colour = invert_transform(T_COLOUR_DEPTH)
    frames, truth = [], []
    for i in range(n):
        spheres = [Sphere((s.center_camera_m[0] + i * drift_m, *s.center_camera_m[1:]), s.radius_m, s.label) for s in SPHERES]
        spheres_d = [Sphere(tuple(T_depth_colour[:3, :3] @ np.asarray(s.center_camera_m) + T_depth_colour[:3, 3]), s.radius_m, s.label)
                     for s in spheres]
        colour, _ = render_spheres(spheres, COLOUR, seed=i)
        depth, _ = render_spheres(spheres_d, DEPTH, seed=i)
        frames.append((colour.rgb, depth.depth_m))
        truth.append(spheres)
    return frames, truth


def record(path: Path, n: int = 6, **kwargs) -> tuple[Path, list]:
    from p2ag.io.realsense import write_recording

    frames, truth = scene_frames(n)
    return write_recording(path, frames, COLOUR, DEPTH, T_COLOUR_DEPTH, **kwargs), truth


def surface_error(fruit: dict, spheres, camera: CameraIntrinsics = COLOUR) -> float:
    """Distance of a fruit's 3D point to the true surface point on its centroid's ray (nearest sphere)."""
    u, v = fruit["centroid_px"]
    d = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    best = math.inf
    for s in spheres:
        c = np.asarray(s.center_camera_m)
        b, a = d @ c, d @ d
        disc = b * b - a * (c @ c - s.radius_m ** 2)
        if disc >= 0:
            best = min(best, float(np.linalg.norm((b - math.sqrt(disc)) / a * d - np.asarray(fruit["xyz_camera_m"]))))
    return best
