"""The edge correction of a colour + depth source: what makes every stage see one convention.

A source (a ROS bag, a RealSense recording or camera) knows its colour camera, perhaps a lens
distortion, and either depth aligned to colour or depth in its own frame with its own camera and
the depth-to-colour transform. :class:`ColourDepthGeometry` turns its raw images into what the
pipeline expects: an undistorted colour image of the pinhole :attr:`camera`, and depth in metres
on the same pixels (:mod:`p2ag.geometry.distortion`, :mod:`p2ag.geometry.registration`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from p2ag.geometry.distortion import Lens, Undistorter
from p2ag.geometry.registration import DepthRegistration
from p2ag.types import CameraIntrinsics

MAX_BASELINE_M = 1.0
"""The farthest apart a depth sensor and its colour camera may be (metres): a transform beyond
it is taken for a wrong frame, not for a camera."""


@dataclass
class ColourDepthGeometry:
    """The colour camera and how raw depth reaches its pixels.

    ``depth_camera`` None: depth comes aligned to the (raw, possibly distorted) colour image and
    is undistorted with the colour lens. Otherwise depth is registered through
    ``T_colour_depth`` (set per frame with :meth:`registration_for`).
    """

    camera: CameraIntrinsics
    colour_lens: Lens | None = None
    depth_camera: CameraIntrinsics | None = None
    depth_lens: Lens | None = None
    _undistort: Undistorter | None = field(default=None, repr=False)
    _registrations: dict[bytes, DepthRegistration] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.colour_lens is not None:
            self._undistort = Undistorter(self.camera, self.colour_lens)

    @property
    def registers(self) -> bool:
        """Whether depth is in its own frame (registered into colour)."""
        return self.depth_camera is not None

    @property
    def depth_size(self) -> tuple[int, int]:
        """(width, height) the raw depth images must have."""
        return (self.depth_camera or self.camera).size

    def rgb(self, rgb: np.ndarray) -> np.ndarray:
        return rgb if self._undistort is None else self._undistort.colour(rgb)

    def registration_for(self, T_colour_depth: np.ndarray) -> DepthRegistration:
        """The registration of this transform (built once per distinct transform, to 0.1 mm / 1e-6)."""
        T = np.asarray(T_colour_depth, dtype=np.float64)
        key = np.round(T[:3], 6).tobytes()
        reg = self._registrations.get(key)
        if reg is None:
            if len(self._registrations) > 8:  # a transform that drifts: keep the cache small
                self._registrations.clear()
            assert self.depth_camera is not None
            reg = self._registrations[key] = DepthRegistration(self.depth_camera, self.camera, T, self.depth_lens)
        return reg

    def depth(self, depth_m: np.ndarray, T_colour_depth: np.ndarray | None = None) -> np.ndarray:
        """Raw depth (metres) on the colour camera's undistorted pixels."""
        if self.depth_camera is not None:
            if T_colour_depth is None:
                raise ValueError("depth in its own frame needs T_colour_depth")
            return self.registration_for(T_colour_depth).register(depth_m)
        return depth_m if self._undistort is None else self._undistort.depth(depth_m)

    def notes(self, where: str = "") -> list[str]:
        out = []
        prefix = f"{where}: " if where else ""
        if self.colour_lens is not None:
            out.append(f"{prefix}colour images are undistorted ({self.colour_lens.model}) before segmentation; "
                       "pixel coordinates in the output are those of the undistorted image")
        if self.depth_camera is not None:
            d = self.depth_camera
            lens = f", {self.depth_lens.model} lens" if self.depth_lens is not None else ""
            out.append(f"{prefix}depth is in its own frame ({d.width}x{d.height}{lens}): registered into the colour camera")
        return out
