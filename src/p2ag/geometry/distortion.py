"""Lens distortion at the edge: images are undistorted once, so every stage sees a pinhole camera.

The models are those of ROS ``sensor_msgs/CameraInfo`` (``distortion_model`` and ``D``), as OpenCV
implements them:

- ``plumb_bob``: radial-tangential (Brown-Conrady), D = k1, k2, p1, p2, k3 (``cv2.undistort``);
- ``rational_polynomial``: D = k1, k2, p1, p2, k3, k4, k5, k6 (OpenCV's 8-coefficient model);
- ``equidistant``: the fisheye model, D = k1, k2, k3, k4 (``cv2.fisheye``).

:class:`Undistorter` builds the remap tables once per camera (``cv2.initUndistortRectifyMap`` or
its fisheye twin) with the same camera matrix K, so an undistorted pixel (u, v) and the pinhole K
give the ray of that pixel; remapping a 640x480 image costs about a millisecond. Colour is
interpolated bilinearly; depth by nearest neighbour (no mixed depths at fruit edges).
A model not in this list, with non-zero coefficients, is an :class:`~p2ag.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.types import CameraIntrinsics

MODELS = {"plumb_bob": (4, 5, 8, 12, 14), "rational_polynomial": (8, 12, 14), "equidistant": (4,)}
"""Supported models and the numbers of coefficients each accepts (OpenCV's layouts)."""

ALIASES = {"brown_conrady": "plumb_bob", "inverse_brown_conrady": "plumb_bob", "kannala_brandt4": "equidistant",
           "fisheye": "equidistant"}
"""Other names of the same models (librealsense's, for instance)."""


@dataclass(frozen=True)
class Lens:
    """A distortion model and its coefficients (OpenCV order)."""

    model: str
    coeffs: tuple[float, ...]

    @classmethod
    def from_model(cls, model: str, coeffs, where: object = None) -> "Lens | None":
        """The lens of a CameraInfo (``distortion_model``, ``D``); None when it does not distort
        (no or all-zero coefficients, whatever the model says). Bad values raise InputError."""
        try:
            d = np.asarray(list(coeffs), dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InputError("distortion coefficients D are not numbers", where) from None
        if not np.all(np.isfinite(d)):
            raise InputError(f"distortion coefficients D hold non-finite values ({d.tolist()})", where)
        if not d.size or not np.any(np.abs(d) > 1e-12):
            return None
        name = ALIASES.get(str(model).strip().lower(), str(model).strip().lower())
        if name not in MODELS:
            raise InputError(f"distortion model {str(model)[:40]!r} is not supported (p2ag undistorts "
                             f"{', '.join(MODELS)}); undistort the images first or give them a supported model", where)
        sizes = MODELS[name]
        if d.size not in sizes:
            if name == "plumb_bob" and d.size < 5 or d.size > max(sizes):
                raise InputError(f"distortion model {name} takes {' or '.join(map(str, sizes))} coefficients, D has {d.size}", where)
            d = np.concatenate([d, np.zeros(min(s for s in sizes if s >= d.size) - d.size)])
        if np.any(np.abs(d) > 1e6):
            raise InputError(f"distortion coefficients D are implausibly large ({d.tolist()})", where)
        return cls(name, tuple(float(x) for x in d))

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.coeffs, dtype=np.float64)


class Undistorter:
    """Undistort the images (and pixels) of one camera; the result obeys the pinhole ``camera``."""

    def __init__(self, camera: CameraIntrinsics, lens: Lens):
        self.camera = camera
        self.lens = lens
        K = camera.K
        size = camera.size
        with np.errstate(all="ignore"):
            if lens.model == "equidistant":
                m1, m2 = cv2.fisheye.initUndistortRectifyMap(K, lens.D, np.eye(3), K, size, cv2.CV_32FC1)
            else:
                m1, m2 = cv2.initUndistortRectifyMap(K, lens.D, np.eye(3), K, size, cv2.CV_32FC1)
        if not (np.all(np.isfinite(m1)) and np.all(np.isfinite(m2))):
            raise InputError(f"distortion {lens.model} {list(lens.coeffs)} does not map the image onto itself")
        self.map_u, self.map_v = m1, m2
        # fixed-point tables for the colour remap (faster than float maps)
        self._fixed = cv2.convertMaps(m1, m2, cv2.CV_16SC2)

    def colour(self, rgb: np.ndarray) -> np.ndarray:
        """The undistorted colour image (bilinear); pixels the lens never saw are black."""
        return cv2.remap(rgb, self._fixed[0], self._fixed[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def depth(self, depth_m: np.ndarray) -> np.ndarray:
        """The undistorted depth image (nearest reading, 0 where none)."""
        d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        return cv2.remap(d, self.map_u, self.map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def points(self, uv_distorted: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) to undistorted pixels (N, 2) of the same K."""
        uv = np.asarray(uv_distorted, dtype=np.float64).reshape(-1, 1, 2)
        K = self.camera.K
        if self.lens.model == "equidistant":
            out = cv2.fisheye.undistortPoints(uv, K, self.lens.D, P=K)
        else:
            out = cv2.undistortPoints(uv, K, self.lens.D, None, None, K,
                                          (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9))
        return out.reshape(-1, 2)


def distort_points(uv_undistorted: np.ndarray, camera: CameraIntrinsics, lens: Lens) -> np.ndarray:
    """Undistorted pixels (N, 2) to where the lens puts them (the forward model)."""
    uv = np.asarray(uv_undistorted, dtype=np.float64).reshape(-1, 2)
    x = np.stack([(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))], axis=1)
    if lens.model == "equidistant":
        out = cv2.fisheye.distortPoints(x[:, None, :2].copy(), camera.K, lens.D)
    else:
        out, _ = cv2.projectPoints(x.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, lens.D)
    return out.reshape(-1, 2)


def distort_image(rgb_undistorted: np.ndarray, camera: CameraIntrinsics, lens: Lens, nearest: bool = False) -> np.ndarray:
    """What a camera with ``lens`` would have seen of an ideal pinhole image (for tests and simulation):
    each distorted pixel samples the undistorted image where its ray lands."""
    w, h = camera.size
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    grid = np.stack([uu.ravel(), vv.ravel()], axis=1)
    src = Undistorter.__new__(Undistorter)
    src.camera, src.lens = camera, lens
    und = src.points(grid).reshape(h, w, 2).astype(np.float32)
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(rgb_undistorted, und[..., 0], und[..., 1], interp, borderMode=cv2.BORDER_CONSTANT)
