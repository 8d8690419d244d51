"""An occupancy grid of the plant built from depth images by ray casting (OctoMap-style, in numpy).

:class:`OccupancyGrid` is a dense voxel grid over a box around the plant. Each voxel holds the
log-odds of being occupied; it starts at 0 (unknown). :meth:`OccupancyGrid.integrate` casts a
subsample of a depth image's pixels from the camera: the voxels a ray passes through before its
reading are observed free, the voxel of the reading occupied (the OctoMap sensor model: hit +0.85,
miss -0.4, clamped). Pixels with no reading (0 or NaN) change nothing; readings beyond the box
free the ray's stretch inside it.

:meth:`OccupancyGrid.expected_gain` is the information a camera pose is expected to bring: rays
from the pose (a coarse image grid) march through the grid, and every unknown voxel they reach
counts with its weight (where fruit can hang) times the ray's transmittance: 1 through free
space, 0 after an occupied voxel, ``1 - UNKNOWN_OCCUPANCY`` per unknown voxel passed (the
occlusion-aware volumetric gain of Delmerico et al., 2018). Every camera pose of a batch is
evaluated at once.

:meth:`OccupancyGrid.line_of_sight` is how clearly a camera at a point would see one fruit: rays
from the eye to points of the fruit's disc (facing the eye) march through the grid up to just in
front of the fruit's surface, each voxel passed counting once: a ray is blocked by an occupied
voxel and loses ``unknown_occupancy`` per unknown one; the answer is the rays' mean transmittance
(a targeted look picks the pose that sees a target best, :mod:`p2ag.harvest.inspect`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from p2ag.types import CameraIntrinsics

L_HIT, L_MISS, L_MIN, L_MAX = 0.85, -0.4, -2.0, 3.5
#: Voxels whose |log-odds| is below this count as unknown.
UNKNOWN_BAND = 0.3
#: Probability that an unknown voxel blocks a ray, for the expected gain.
UNKNOWN_OCCUPANCY = 0.15


@dataclass
class GridBox:
    """The box a grid covers: its lower corner (base frame, m), voxel size and shape."""

    origin_m: np.ndarray  # (3,)
    voxel_m: float
    shape: tuple[int, int, int]

    @classmethod
    def around(cls, center_m: np.ndarray, half_extent_m: np.ndarray, voxel_m: float) -> "GridBox":
        c = np.asarray(center_m, float).reshape(3)
        h = np.asarray(half_extent_m, float).reshape(3)
        shape = tuple(int(x) for x in np.ceil(2 * h / voxel_m))
        return cls(c - h, float(voxel_m), shape)  # type: ignore[arg-type]

    @property
    def upper_m(self) -> np.ndarray:
        return self.origin_m + self.voxel_m * np.asarray(self.shape)

    def centers(self) -> np.ndarray:
        """(X, Y, Z, 3) voxel centres."""
        axes = [self.origin_m[i] + self.voxel_m * (np.arange(self.shape[i]) + 0.5) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def flat_index(self, points: np.ndarray) -> np.ndarray:
        """Flat voxel index of each point (N, ..., 3); -1 outside the box."""
        ijk = np.floor((points - self.origin_m) / self.voxel_m).astype(np.int64)
        shape = np.asarray(self.shape)
        inside = np.all((ijk >= 0) & (ijk < shape), axis=-1)
        flat = (ijk[..., 0] * shape[1] + ijk[..., 1]) * shape[2] + ijk[..., 2]
        return np.where(inside, flat, -1)

    def clipped_index(self, origins: np.ndarray, dirs: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Flat voxel index of ``origins + t dirs`` (rays (..., 3), samples (..., n)), each axis
        clipped into the box (for samples already known to lie inside it, up to rounding)."""
        inv = np.float32(1.0 / self.voxel_m)
        flat = np.zeros(t.shape, np.int32)
        for ax in range(3):
            o = ((origins[..., ax] - np.float32(self.origin_m[ax])) * inv).astype(np.float32)[..., None]
            q = t * (dirs[..., ax] * inv).astype(np.float32)[..., None]
            q += o
            i = q.astype(np.int32)
            np.clip(i, 0, self.shape[ax] - 1, out=i)
            if ax:
                flat *= self.shape[ax]
                flat += i
            else:
                flat = i
        return flat


def _box_interval(origins: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: for rays ``origins + t dirs`` (N, 3), the ``t`` at which each enters and leaves the box."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - origins) * inv
        t1 = (hi - origins) * inv
    tmin = np.nanmax(np.minimum(t0, t1), axis=-1)
    tmax = np.nanmin(np.maximum(t0, t1), axis=-1)
    return np.maximum(tmin, 0.0), tmax


def camera_rays(camera: CameraIntrinsics, T_base_cam: np.ndarray, step_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit ray directions in the base frame for every ``step_px``-th pixel, the pixels (v, u) and
    each ray's z per metre along it (depth = t * cos)."""
    us = np.arange(step_px // 2, camera.width, step_px)
    vs = np.arange(step_px // 2, camera.height, step_px)
    uu, vv = np.meshgrid(us, vs)
    d_cam = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu, dtype=float)], -1).reshape(-1, 3)
    norm = np.linalg.norm(d_cam, axis=1)
    d_cam = d_cam / norm[:, None]
    T = np.asarray(T_base_cam, float)
    return d_cam @ T[:3, :3].T, np.stack([vv.ravel(), uu.ravel()], 1), 1.0 / norm


class OccupancyGrid:
    """Log-odds voxel grid of one look (see the module doc)."""

    def __init__(self, box: GridBox, step_px: int = 8):
        self.box = box
        self.step_px = int(step_px)
        self.log_odds = np.zeros(int(np.prod(box.shape)), np.float32)

    # -------------------------------------------------------------- building
    def integrate(self, depth_m: np.ndarray, camera: CameraIntrinsics, T_base_cam: np.ndarray,
                  max_range_m: float = 2.0) -> int:
        """Cast every ``step_px``-th pixel of ``depth_m`` (metres, 0/NaN no reading); returns the rays used."""
        dirs, pix, cos = camera_rays(camera, T_base_cam, self.step_px)
        z = np.asarray(depth_m, np.float32)[pix[:, 0], pix[:, 1]].astype(float)
        ok = np.isfinite(z) & (z > 0)
        dirs, t_hit = dirs[ok], z[ok] / cos[ok]
        origin = np.asarray(T_base_cam, float)[:3, 3]
        t_in, t_out = _box_interval(np.broadcast_to(origin, dirs.shape), dirs, self.box.origin_m, self.box.upper_m)
        keep = t_out > t_in
        dirs, t_hit, t_in, t_out = dirs[keep], t_hit[keep], t_in[keep], np.minimum(t_out[keep], max_range_m)
        if len(dirs) == 0:
            return 0
        v = self.box.voxel_m
        step = 0.7 * v
        n = int(np.ceil(float(np.max(t_out - t_in)) / step)) + 1
        t = (t_in[:, None] + step * np.arange(n)[None, :]).astype(np.float32)  # (R, n)
        free = t < (np.minimum(t_hit, t_out) - 0.5 * v)[:, None]
        idx = self.box.clipped_index(np.broadcast_to(origin, dirs.shape).astype(np.float32), dirs.astype(np.float32), t)
        size = self.log_odds.size
        free_idx = idx[free]
        hit_pts = origin + t_hit[:, None] * dirs
        hit_idx = self.box.flat_index(hit_pts)
        hit_idx = hit_idx[(hit_idx >= 0) & (t_hit <= t_out)]
        n_free = np.bincount(free_idx, minlength=size)
        n_hit = np.bincount(hit_idx, minlength=size)
        self.log_odds += (L_HIT * np.minimum(n_hit, 2) + L_MISS * np.minimum(n_free, 2) * (n_hit == 0)).astype(np.float32)
        np.clip(self.log_odds, L_MIN, L_MAX, out=self.log_odds)
        return int(len(dirs))

    # -------------------------------------------------------------- reading
    def line_of_sight(self, eyes_m: np.ndarray, center_m: np.ndarray, radius_m: float, n_ring: int = 8,
                      ring_share: float = 0.6, unknown_occupancy: float = 0.3) -> np.ndarray:
        """Mean transmittance (0..1) from each eye of ``eyes_m`` (K, 3) to the fruit at ``center_m``
        of ``radius_m``: one ray to its centre and ``n_ring`` to a ring at ``ring_share`` of its
        radius on the disc facing the eye, each ending one voxel before the fruit's near surface
        (the fruit's own voxels do not block it). Per ray, every voxel passed counts once: occupied
        gives 0, unknown multiplies by ``1 - unknown_occupancy``, free and outside the box by 1. An
        eye within the fruit's radius (plus a voxel) of its centre gets 0."""
        eyes = np.asarray(eyes_m, float).reshape(-1, 3)
        c = np.asarray(center_m, float).reshape(3)
        r = float(radius_m)
        v = self.box.voxel_m
        out = np.zeros(len(eyes))
        for k, eye in enumerate(eyes):
            d = c - eye
            dist = float(np.linalg.norm(d))
            if dist <= r + v:
                continue
            u = d / dist
            a = np.cross(u, [0.0, 0.0, 1.0])
            if np.linalg.norm(a) < 1e-6:
                a = np.cross(u, [1.0, 0.0, 0.0])
            a /= np.linalg.norm(a)
            b = np.cross(u, a)
            th = 2 * np.pi * np.arange(n_ring) / max(n_ring, 1)
            rho = ring_share * r
            pts = np.vstack([c, c + rho * (np.cos(th)[:, None] * a + np.sin(th)[:, None] * b)])  # (R, 3)
            rays = pts - eye
            length = np.linalg.norm(rays, axis=1)
            dirs = rays / length[:, None]
            # the near surface along a ray to a disc point at rho from the centre lies sqrt(r^2 - rho^2) before it
            depth = np.sqrt(max(r * r - rho * rho, 0.0))
            t_end = length - np.where(np.arange(len(pts)) == 0, r, depth) - v
            step = 0.5 * v
            n = int(np.ceil(float(np.max(t_end)) / step)) + 1
            t = step * np.arange(n)[None, :]  # (1, n)
            valid = t < t_end[:, None]
            idx = self.box.flat_index(eye + t[..., None] * dirs[:, None, :])  # (R, n), -1 outside
            new = np.ones(idx.shape, bool)
            new[:, 1:] = idx[:, 1:] != idx[:, :-1]  # each voxel once per ray
            lo = np.where(idx >= 0, self.log_odds[np.maximum(idx, 0)], 0.0)
            inside = valid & new & (idx >= 0)
            occ = (inside & (lo >= UNKNOWN_BAND)).any(axis=1)
            n_unk = (inside & (np.abs(lo) < UNKNOWN_BAND)).sum(axis=1)
            trans = np.where(occ, 0.0, (1.0 - float(unknown_occupancy)) ** n_unk)
            out[k] = float(trans.mean())
        return out

    @property
    def unknown(self) -> np.ndarray:
        return np.abs(self.log_odds) < UNKNOWN_BAND

    @property
    def occupied(self) -> np.ndarray:
        return self.log_odds >= UNKNOWN_BAND

    def counts(self) -> dict[str, int]:
        occ, unk = int(self.occupied.sum()), int(self.unknown.sum())
        return {"occupied": occ, "unknown": unk, "free": int(self.log_odds.size - occ - unk)}

    def expected_gain(self, weights: np.ndarray, T_base_cams: np.ndarray, camera: CameraIntrinsics,
                      rays: tuple[int, int] = (16, 12), max_range_m: float = 1.2,
                      unknown_occupancy: float = UNKNOWN_OCCUPANCY) -> np.ndarray:
        """Expected weighted unknown volume (m^3) seen from each pose of ``T_base_cams`` (K, 4, 4);
        ``weights`` is one number per voxel (flat, as ``log_odds``); ``unknown_occupancy``: the
        probability that an unknown voxel blocks the ray."""
        Ts = np.asarray(T_base_cams, float).reshape(-1, 4, 4)
        w_img, h_img = rays
        us = (np.arange(w_img) + 0.5) * camera.width / w_img
        vs = (np.arange(h_img) + 0.5) * camera.height / h_img
        uu, vv = np.meshgrid(us, vs)
        d_cam = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], -1).reshape(-1, 3)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        dirs = np.matmul(Ts[:, :3, :3], d_cam.T).transpose(0, 2, 1)  # (K, R, 3)
        origins = np.broadcast_to(Ts[:, None, :3, 3], dirs.shape)
        t_in, t_out = _box_interval(origins, dirs, self.box.origin_m, self.box.upper_m)
        t_out = np.minimum(t_out, max_range_m)
        step = self.box.voxel_m
        n = int(np.ceil(float(np.max(np.maximum(t_out - t_in, 0))) / step)) + 1
        t = (t_in[..., None] + step * np.arange(n)).astype(np.float32)  # (K, R, n)
        valid = t < t_out[..., None]
        idx = self.box.clipped_index(origins.astype(np.float32), dirs.astype(np.float32), t)
        lo = self.log_odds[idx]
        unk = (np.abs(lo) < UNKNOWN_BAND) & valid
        occ = (lo >= UNKNOWN_BAND) & valid
        # transmittance before each sample: 0 after an occupied voxel, (1 - p) per unknown one passed
        open_ = ~np.logical_or.accumulate(occ, axis=-1)
        n_unk_before = np.cumsum(unk, axis=-1, dtype=np.int16) - unk
        seen = unk & open_
        k_idx = np.nonzero(seen)
        table = (1.0 - float(unknown_occupancy)) ** np.arange(n + 1, dtype=np.float32)
        contrib = table[n_unk_before[seen]] * np.asarray(weights, np.float32)[idx[seen]]
        gain = np.bincount(k_idx[0], weights=contrib, minlength=len(Ts))
        # each sample stands for the volume of one voxel (rays are about a voxel apart near the plant)
        return gain * self.box.voxel_m**3
