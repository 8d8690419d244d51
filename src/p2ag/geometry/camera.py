"""The pinhole model: equation (1) of the paper and its inverse."""

from __future__ import annotations

import numpy as np

from p2ag.types import CameraIntrinsics


def backproject(u: np.ndarray | float, v: np.ndarray | float, depth_m: np.ndarray | float, camera: CameraIntrinsics) -> np.ndarray:
    """Pixel (u, v) with depth z to a camera-frame point: x = z (u - cx) / fx, y = z (v - cy) / fy, z.

    Broadcasts; returns (..., 3).
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    z = np.asarray(depth_m, dtype=np.float64)
    x = z * (u - camera.cx) / camera.fx
    y = z * (v - camera.cy) / camera.fy
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def project(points_camera_m: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
    """Camera-frame points (..., 3) to pixels (..., 2); points must have z > 0."""
    p = np.asarray(points_camera_m, dtype=np.float64)
    z = p[..., 2]
    u = camera.fx * p[..., 0] / z + camera.cx
    v = camera.fy * p[..., 1] / z + camera.cy
    return np.stack([u, v], axis=-1)


def depth_to_points(depth_m: np.ndarray, camera: CameraIntrinsics, mask: np.ndarray | None = None) -> np.ndarray:
    """Back-project every valid depth pixel (inside ``mask`` if given) to (M, 3) camera points."""
    valid = np.isfinite(depth_m) & (depth_m > 0)
    if mask is not None:
        valid &= mask
    v, u = np.nonzero(valid)
    return backproject(u, v, depth_m[v, u], camera)
