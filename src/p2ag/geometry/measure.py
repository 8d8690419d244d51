"""Measure every segmented fruit in one view: the paper's section 3.4, step by step.

For each mask: area and centroid from moments, bounding box, depth at the centroid (with the
mask-median fallback), the 3D point by equation (1), the fruit width w_f from the two ends of
the mask on the centroid row, and all of it in the robot-base frame when ``T_base_cam`` is known. With
depth, also how much of the mask's outline is the fruit's own edge (not a leaf's, a neighbour's or the
image border's) and the radius of the smallest circle enclosing the mask (:mod:`p2ag.geometry.silhouette`),
which a partly hidden fruit does not shrink as it shrinks the width.
"""

from __future__ import annotations

import math

import numpy as np

from p2ag.geometry.camera import backproject
from p2ag.geometry.depth import erode_mask, sample_depth, valid_depth
from p2ag.geometry.moments import mask_bbox, mask_moments
from p2ag.geometry.silhouette import enclosing_circle, free_edge_share, radius_on_cone
from p2ag.geometry.transforms import apply_transform
from p2ag.types import CameraIntrinsics, FruitObservation, Instances

MAX_SURFACE_POINTS = 400  # sample of masked surface points kept per observation (for the map's sphere fit)
#: Depths (m) an RGB-D / stereo camera on a harvester's wrist measures reliably. A detection whose depth
#: lies outside is measured but marked ``not_mapped`` (the map leaves it out; the per-frame JSON says why).
DEFAULT_WORKING_RANGE_M = (0.15, 1.2)
END_SEARCH_PX = 6  # how far inward from a row end to look for a valid depth reading


def row_extent(mask: np.ndarray, u: float, v: float) -> tuple[int, int, int] | None:
    """``(row, first_col, last_col)`` of the mask's run on the centroid row.

    Takes the run that contains the centroid column (or the longest run of the row); when the
    centroid row is empty, the nearest non-empty row.
    """
    h = mask.shape[0]
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    r = int(round(v)) if math.isfinite(v) else int(rows[rows.size // 2])
    r = min(max(r, 0), h - 1)
    if not mask[r].any():
        r = int(rows[np.argmin(np.abs(rows - r))])
    cols = np.flatnonzero(mask[r])
    breaks = np.flatnonzero(np.diff(cols) > 1)
    starts = np.concatenate([[cols[0]], cols[breaks + 1]])
    ends = np.concatenate([cols[breaks], [cols[-1]]])
    uc = int(round(u)) if math.isfinite(u) else -1
    inside = np.flatnonzero((starts <= uc) & (uc <= ends))
    k = int(inside[0]) if inside.size else int(np.argmax(ends - starts))
    return r, int(starts[k]), int(ends[k])


def _end_depth(depth_m: np.ndarray, valid: np.ndarray, row: int, col: int, step: int, limit: int, z_ref: float, tol: float) -> float:
    """Depth of a row end: the first valid reading within ``limit`` px inward that agrees with z_ref."""
    w = depth_m.shape[1]
    for k in range(limit):
        c = col + step * k
        if not (0 <= c < w):
            break
        if valid[row, c] and abs(float(depth_m[row, c]) - z_ref) <= tol:
            return float(depth_m[row, c])
    return z_ref


def fruit_width(depth_m: np.ndarray, mask: np.ndarray, centroid_uv: tuple[float, float], z_ref: float, camera: CameraIntrinsics) -> tuple[float, np.ndarray] | None:
    """Width w_f in metres and the two back-projected ends (2, 3) in the camera frame.

    The ends are the outer pixel edges of the centroid row's run (first column - 0.5, last
    column + 0.5), each back-projected with its own depth reading when one close to the fruit's
    depth lies within a few pixels inward, else with the fruit's depth ``z_ref``.
    """
    ext = row_extent(mask, *centroid_uv)
    if ext is None:
        return None
    row, c0, c1 = ext
    approx = z_ref * (c1 - c0 + 1) / camera.fx
    tol = 0.75 * approx + 0.005
    valid = valid_depth(depth_m)
    limit = max(1, min(END_SEARCH_PX, (c1 - c0) // 2 + 1))
    z_left = _end_depth(depth_m, valid, row, c0, +1, limit, z_ref, tol)
    z_right = _end_depth(depth_m, valid, row, c1, -1, limit, z_ref, tol)
    ends = np.stack([backproject(c0 - 0.5, row, z_left, camera), backproject(c1 + 0.5, row, z_right, camera)])
    return float(np.linalg.norm(ends[1] - ends[0])), ends


def surface_points(depth_m: np.ndarray, region: np.ndarray, camera: CameraIntrinsics, max_points: int = MAX_SURFACE_POINTS) -> np.ndarray:
    """An evenly spaced (deterministic) sample of the valid depth points in ``region``, camera frame."""
    v, u = np.nonzero(region & valid_depth(depth_m))
    if v.size > max_points:
        idx = np.linspace(0, v.size - 1, max_points).round().astype(int)
        v, u = v[idx], u[idx]
    return backproject(u, v, depth_m[v, u], camera).reshape(-1, 3)


def measure(
    instances: Instances,
    depth_m: np.ndarray | None,
    camera: CameraIntrinsics,
    T_base_cam: np.ndarray | None = None,
    view: str = "",
    keep_masks: bool = False,
    working_range_m: tuple[float, float] | None = DEFAULT_WORKING_RANGE_M,
) -> list[FruitObservation]:
    """One :class:`FruitObservation` per instance (ids 0..N-1 in the instances' order).

    Without depth, the 3D fields stay None; without ``T_base_cam``, the base-frame fields do. A
    depth outside ``working_range_m`` is kept but the observation's ``not_mapped`` says so
    (:func:`out_of_range_reason`).
    """
    observations: list[FruitObservation] = []
    for i in range(len(instances)):
        full_mask = instances.masks[i]
        box = mask_bbox(full_mask)
        # work on the mask's box plus a margin (for the depth-edge window): same numbers, less work
        h, w = full_mask.shape
        x0, y0 = max(int(box[0]) - 2, 0), max(int(box[1]) - 2, 0)
        x1, y1 = min(int(box[2]) + 2, w), min(int(box[3]) + 2, h)
        mask = full_mask[y0:y1, x0:x1]
        area, cu, cv = mask_moments(mask)
        obs = FruitObservation(
            id=i,
            view=view,
            bbox_xyxy=box if area > 0 else instances.boxes[i].copy(),
            score=float(instances.scores[i]),
            area_px=area,
            centroid_px=np.array([cu + x0, cv + y0]),
            mask=full_mask if keep_masks else None,
            border_px=int(min(box[0], box[1], w - box[2], h - box[3])) if area > 0 else None,
        )
        if depth_m is not None and area > 0:
            depth = depth_m[y0:y1, x0:x1]
            crop_cam = CameraIntrinsics(camera.fx, camera.fy, camera.cx - x0, camera.cy - y0, x1 - x0, y1 - y0)
            eroded = erode_mask(mask)
            sample = sample_depth(depth, mask, (cu, cv), eroded=eroded, fx=camera.fx)
            obs.valid_depth_px = sample.valid_px
            if sample.depth_m is not None:
                z = sample.depth_m
                obs.depth_m = z
                obs.depth_source = sample.source
                obs.xyz_camera_m = backproject(cu, cv, z, crop_cam)
                width = fruit_width(depth, mask, (cu, cv), z, crop_cam)
                if width is not None:
                    obs.width_m, obs.width_ends_camera_m = width
                obs.points_camera_m = surface_points(depth, eroded, crop_cam)
                obs.edge_free_share = free_edge_share(mask, depth)
                circle = enclosing_circle(mask)
                if circle is not None:
                    obs.enclosing_radius_m = radius_on_cone(obs.points_camera_m, circle[0], circle[1], crop_cam)
                if T_base_cam is not None:
                    obs.xyz_base_m = apply_transform(T_base_cam, obs.xyz_camera_m)
                    if obs.width_ends_camera_m is not None:
                        obs.width_ends_base_m = apply_transform(T_base_cam, obs.width_ends_camera_m)
                    obs.points_base_m = apply_transform(T_base_cam, obs.points_camera_m)
                obs.not_mapped = out_of_range_reason(z, working_range_m)
        observations.append(obs)
    return observations


def out_of_range_reason(depth_m: float | None, working_range_m: tuple[float, float] | None) -> str | None:
    """Why a detection at ``depth_m`` is not mapped (outside the camera's working range), or None."""
    if depth_m is None or working_range_m is None:
        return None
    lo, hi = working_range_m
    if lo <= depth_m <= hi:
        return None
    return f"depth {depth_m:.3f} m outside the camera's working range {lo:.2f}-{hi:.2f} m"
