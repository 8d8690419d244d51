"""Depth in its own frame, registered into the colour camera (as librealsense's ``align`` does).

Each depth pixel is a small square of the depth image. Its two opposite corners (u - 1/2, v - 1/2)
and (u + 1/2, v + 1/2) are back-projected at the pixel's depth, moved into the colour camera by
``T_colour_depth`` and projected; the pixel then covers every colour pixel of the rectangle between
the two projections, so a depth image of lower resolution than the colour image leaves no gaps.
Where several depth pixels cover one colour pixel the nearer one wins (a z-buffer). Colour pixels
that no depth pixel covers stay 0 (no reading). The value written is the depth (z) of the depth
pixel's centre in the colour camera's frame, what the rest of the pipeline expects.

Differences to librealsense's align, both small: librealsense writes the depth-camera z (not the
colour-camera z; they differ by the depth change along the baseline, under a millimetre for a D4xx
at 0.5 m), and lets a later pixel overwrite an earlier one instead of keeping the nearer.

The corners' rays are computed once per camera pair (lens distortion of the depth camera included,
through OpenCV's undistortPoints); a frame then costs a few vectorised numpy passes.
"""

from __future__ import annotations

import numpy as np

from p2ag.geometry.distortion import Lens, Undistorter
from p2ag.types import CameraIntrinsics

MAX_FOOTPRINT_PX = 12
"""The widest (and tallest) rectangle one depth pixel may cover in the colour image; larger ones
(a depth pixel right in front of the lens) are clipped to it."""


def pixel_rays(camera: CameraIntrinsics, u: np.ndarray, v: np.ndarray, lens: Lens | None = None) -> np.ndarray:
    """Rays (..., 3) with z = 1 of pixels (u, v) of a camera, through its lens when given."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if lens is not None:
        und = Undistorter.__new__(Undistorter)
        und.camera, und.lens = camera, lens
        uv = und.points(np.stack([u.ravel(), v.ravel()], axis=1))
        u, v = uv[:, 0].reshape(u.shape), uv[:, 1].reshape(v.shape)
    return np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1)


class DepthRegistration:
    """Register depth images of ``depth_camera`` into the (pinhole, undistorted) ``colour_camera``.

    ``T_colour_depth`` maps depth-camera points to colour-camera points; ``depth_lens`` is the depth
    camera's distortion (None: a pinhole depth image, as a RealSense's is).
    """

    def __init__(self, depth_camera: CameraIntrinsics, colour_camera: CameraIntrinsics, T_colour_depth: np.ndarray,
                 depth_lens: Lens | None = None):
        self.depth_camera, self.colour_camera = depth_camera, colour_camera
        self.T_colour_depth = np.asarray(T_colour_depth, dtype=np.float64)
        R, t = self.T_colour_depth[:3, :3], self.T_colour_depth[:3, 3]
        w, h = depth_camera.size
        # corner grid (h + 1, w + 1): pixel (v, u) has corners (v, u) and (v + 1, u + 1)
        cu, cv = np.meshgrid(np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5)
        corners = pixel_rays(depth_camera, cu, cv, depth_lens) @ R.T
        pu, pv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        centres = pixel_rays(depth_camera, pu, pv, depth_lens) @ R.T
        # per pixel, the rotated rays of its two corners and its centre, one contiguous array per component
        self._rays = [np.ascontiguousarray(r[..., k].reshape(-1), dtype=np.float32)
                      for r in (corners[:-1, :-1], corners[1:, 1:], centres) for k in range(3)]
        self._t = [np.float32(x) for x in t]

    def register(self, depth_m: np.ndarray) -> np.ndarray:
        """The depth image (depth camera's size, metres, 0/NaN = none) as float32 metres of the
        colour camera's size, 0 where no depth pixel lands."""
        cam = self.colour_camera
        W, H = cam.size
        z = np.asarray(depth_m, dtype=np.float32).reshape(-1)
        out = np.full(W * H, np.inf, np.float32)
        keep = np.flatnonzero(np.isfinite(z) & (z > 0))
        if keep.size:
            full = keep.size > 0.6 * z.size  # mostly valid: compute on whole arrays, not on gathered ones
            zz = z if full else z[keep]
            rays = self._rays if full else [r[keep] for r in self._rays]
            tx, ty, tz = self._t
            fx, fy, cx, cy = np.float32(cam.fx), np.float32(cam.fy), np.float32(cam.cx), np.float32(cam.cy)
            with np.errstate(all="ignore"):
                za, zb, zc = zz * rays[2] + tz, zz * rays[5] + tz, zz * rays[8] + tz
                ua, va = fx * (zz * rays[0] + tx) / za + cx, fy * (zz * rays[1] + ty) / za + cy
                ub, vb = fx * (zz * rays[3] + tx) / zb + cx, fy * (zz * rays[4] + ty) / zb + cy
                # the colour pixels (centres at integers) between the two projected corners, rounded as librealsense does
                x0, x1 = np.floor(np.minimum(ua, ub) + 0.5), np.floor(np.maximum(ua, ub) + 0.5)
                y0, y1 = np.floor(np.minimum(va, vb) + 0.5), np.floor(np.maximum(va, vb) + 0.5)
                ok = (za > 1e-6) & (zb > 1e-6) & (zc > 1e-6) & (x1 >= 0) & (x0 < W) & (y1 >= 0) & (y0 < H)
                if full:
                    ok &= (z > 0) & np.isfinite(z)
            sel = np.flatnonzero(ok)
            # clip each rectangle to the image once, so that the passes below need no bounds checks
            x0 = np.maximum(x0[sel], 0).astype(np.int64)
            y0 = np.maximum(y0[sel], 0).astype(np.int64)
            nx = np.clip(np.minimum(x1[sel], W - 1) - x0 + 1, 1, MAX_FOOTPRINT_PX).astype(np.int64)
            ny = np.clip(np.minimum(y1[sel], H - 1) - y0 + 1, 1, MAX_FOOTPRINT_PX).astype(np.int64)
            base, zc = y0 * W + x0, zc[sel]
            for dy in range(int(ny.max(initial=0))):
                if dy:  # the pixels whose rectangle is taller than dy, gathered once per row
                    m = np.flatnonzero(ny > dy)
                    base, zc, nx, ny = base[m], zc[m], nx[m], ny[m]
                b, zr, nr = base + dy * W, zc, nx
                for dx in range(int(nr.max(initial=0))):
                    if dx:
                        m = np.flatnonzero(nr > dx)
                        b, zr, nr = b[m], zr[m], nr[m]
                    np.minimum.at(out, b + dx, zr)
        out[np.isinf(out)] = 0.0
        return out.reshape(H, W)
