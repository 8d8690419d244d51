"""Ground truth for one rendered view, computed exactly from the fruit ellipsoids.

The unoccluded silhouette of a fruit is found analytically (does the pixel's ray hit the
ellipsoid?) over the whole image plane, including the part outside the image, so
``visible_fraction`` = visible mask pixels / silhouette pixels says how much of the fruit the
camera really sees (occlusion by leaves, other fruit and the image border alike). The same
ray-ellipsoid intersection gives the exact depth of the fruit surface along any pixel's ray.
"""

from __future__ import annotations

import numpy as np

from p2ag.geometry.transforms import invert_transform
from p2ag.sim.plant import FruitSpec
from p2ag.types import CameraIntrinsics


def fruit_in_camera(fruit: FruitSpec, T_base_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and the 3x3 quadric ``M`` (x - c)^T M (x - c) = 1 of the fruit, camera frame."""
    T_cam_base = invert_transform(T_base_cam)
    c = T_cam_base[:3, :3] @ fruit.center_base_m + T_cam_base[:3, 3]
    R = T_cam_base[:3, :3] @ fruit.R_base_fruit
    M = R @ np.diag(1.0 / np.asarray(fruit.radii_m, float) ** 2) @ R.T
    return c, M


def ray_depths(fruit: FruitSpec, T_base_cam: np.ndarray, camera: CameraIntrinsics, uv: np.ndarray) -> np.ndarray:
    """Depth (z along the optical axis, m) where each pixel's ray first meets the fruit surface;
    0 where it misses (or the fruit is behind the camera)."""
    c, M = fruit_in_camera(fruit, T_base_cam)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    d = np.column_stack([(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))])
    Md = d @ M
    a = np.einsum("ij,ij->i", Md, d)
    b = -2.0 * (Md @ c)
    cc = float(c @ M @ c) - 1.0
    disc = b * b - 4 * a * cc
    out = np.zeros(len(uv))
    hit = disc >= 0
    t = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])
    t = np.where(t > 0, t, 0.0)
    out[hit] = t  # d has z = 1, so t is the depth along the optical axis
    return out


def silhouette_bounds(fruit: FruitSpec, T_base_cam: np.ndarray, camera: CameraIntrinsics, margin_px: int = 2) -> tuple[int, int, int, int] | None:
    """Pixel box (u0, v0, u1, v1) (exclusive ends) that holds the fruit's projection, from its
    bounding sphere; None when the fruit is not entirely in front of the camera."""
    c, _ = fruit_in_camera(fruit, T_base_cam)
    r = float(np.max(fruit.radii_m))
    if c[2] - r <= 1e-3:
        return None
    # tangent cone of the bounding sphere, conservatively: project c +- r / cos
    dist = np.linalg.norm(c)
    s = r / np.sqrt(max(dist * dist - r * r, 1e-12)) * dist
    xs = [(c[0] + sx * s) / (c[2] - r) for sx in (-1, 1)] + [(c[0] + sx * s) / (c[2] + r) for sx in (-1, 1)]
    ys = [(c[1] + sy * s) / (c[2] - r) for sy in (-1, 1)] + [(c[1] + sy * s) / (c[2] + r) for sy in (-1, 1)]
    u0 = int(np.floor(camera.cx + camera.fx * min(xs))) - margin_px
    u1 = int(np.ceil(camera.cx + camera.fx * max(xs))) + margin_px + 1
    v0 = int(np.floor(camera.cy + camera.fy * min(ys))) - margin_px
    v1 = int(np.ceil(camera.cy + camera.fy * max(ys))) + margin_px + 1
    return u0, v0, u1, v1


MAX_SILHOUETTE_SPAN_PX = 4000


def silhouette_area_px(fruit: FruitSpec, T_base_cam: np.ndarray, camera: CameraIntrinsics) -> int:
    """Number of pixel centres, on the unbounded image plane, whose ray hits the fruit."""
    box = silhouette_bounds(fruit, T_base_cam, camera)
    if box is None:
        return 0
    u0, v0, u1, v1 = box
    if u1 - u0 > MAX_SILHOUETTE_SPAN_PX or v1 - v0 > MAX_SILHOUETTE_SPAN_PX:
        return 0  # camera (almost) touching the fruit: no meaningful view
    uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    z = ray_depths(fruit, T_base_cam, camera, np.column_stack([uu.ravel(), vv.ravel()]))
    return int(np.count_nonzero(z > 0))


def mask_bbox_xyxy(mask: np.ndarray) -> list[float] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return [float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)]


def view_truth(fruits: list[FruitSpec], instance_ids: np.ndarray, T_base_cam: np.ndarray, camera: CameraIntrinsics) -> dict[int, dict]:
    """Per fruit: ``visible_fraction`` (0..1), ``bbox_xyxy`` (None when unseen), ``area_px``,
    ``silhouette_px`` (unoccluded, unbounded), ``center_px`` (the centre's projection, or None
    when behind the camera) and ``center_visible`` (whether that pixel shows this fruit: a thin
    stem or another fruit in front can hide it even when most of the fruit is visible)."""
    out: dict[int, dict] = {}
    T_cam_base = invert_transform(T_base_cam)
    h, w = instance_ids.shape[:2]
    counts = np.bincount(instance_ids.ravel(), minlength=65536) if instance_ids.size else np.zeros(65536, int)
    for f in fruits:
        area = int(counts[f.id]) if f.id < counts.size else 0
        sil = silhouette_area_px(f, T_base_cam, camera)
        frac = 0.0 if sil == 0 else min(1.0, area / sil)
        bbox = mask_bbox_xyxy(instance_ids == f.id) if area else None
        p = T_cam_base[:3, :3] @ f.center_base_m + T_cam_base[:3, 3]
        center_px, center_visible = None, False
        if p[2] > 1e-6:
            u, v = camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy
            center_px = [round(float(u), 3), round(float(v), 3)]
            ui, vi = int(round(u)), int(round(v))
            center_visible = bool(0 <= ui < w and 0 <= vi < h and instance_ids[vi, ui] == f.id)
        out[f.id] = {"visible_fraction": round(float(frac), 4), "bbox_xyxy": bbox, "area_px": area, "silhouette_px": sil,
                     "center_px": center_px, "center_visible": center_visible}
    return out
