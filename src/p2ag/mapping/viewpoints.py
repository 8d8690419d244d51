"""Camera viewpoints around a plant: the paper's quarter sphere, and random poses for training data.

All poses are ``T_base_cam`` of an OpenCV optical camera (x right, y down, z forward) in the
robot base frame (z up), looking at the plant's centroid, with the world's up appearing up in
the image.

The quarter sphere is centred on the plant centroid. Its pole axis is the horizontal direction
from the plant towards the robot (``towards_robot``, by default the base frame's -x for a plant
standing in front of the robot along +x). The four stops are

- ``centre``: on that axis, at ``radius`` from the centroid, at the centroid's height;
- ``left`` / ``right``: rotated about the vertical by ``+side_angle`` / ``-side_angle`` (left is
  the robot's left, the base frame's +y side when the plant is along +x);
- ``top``: raised by ``top_angle`` above the centre stop, looking down on the plant.

``random_viewpoints`` draws poses on the same front hemisphere (azimuth and elevation uniform
in the given ranges, distance uniform in ``radius_range``), with a small random roll and a
small random offset of the look-at point, for making training data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from p2ag.geometry.transforms import look_at, make_transform, rot_z

QUARTER_SPHERE_NAMES = ("left", "centre", "right", "top")


@dataclass(frozen=True)
class Viewpoint:
    """One requested camera pose: its name, ``T_base_cam`` and the point it looks at."""

    name: str
    T_base_cam: np.ndarray  # (4, 4) OpenCV optical camera in the base frame
    target_base_m: np.ndarray  # (3,) the look-at point

    @property
    def eye_base_m(self) -> np.ndarray:
        return self.T_base_cam[:3, 3].copy()


def _horizontal_unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3).copy()
    v[2] = 0.0
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ValueError("towards_robot must have a horizontal component")
    return v / n


def sphere_point(centroid: np.ndarray, towards_robot: np.ndarray, radius: float, azimuth: float, elevation: float) -> np.ndarray:
    """Point on the sphere around ``centroid``: azimuth about the vertical (positive = robot's left
    when looking at the plant from the robot), elevation above the horizontal."""
    axis = _horizontal_unit(towards_robot)
    # rot_z(+a) turns counter-clockwise seen from above; for a plant along +x (axis -x) that
    # would move the stop to the robot's right (-y), hence the minus sign.
    d = rot_z(-azimuth) @ axis
    d = math.cos(elevation) * d + math.sin(elevation) * np.array([0.0, 0.0, 1.0])
    return np.asarray(centroid, dtype=np.float64).reshape(3) + radius * d


def look_from(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """``T_base_cam`` at ``eye`` looking at ``target`` with the base z up in the image, then
    rolled by ``roll`` radians about the optical axis."""
    T = look_at(eye, target, up=(0.0, 0.0, 1.0))
    if roll:
        T = T @ make_transform(rot_z(roll))
    return T


def quarter_sphere_viewpoints(
    centroid_base_m: np.ndarray,
    radius: float = 0.45,
    side_angle: float = math.radians(35.0),
    top_angle: float = math.radians(40.0),
    towards_robot: np.ndarray = (-1.0, 0.0, 0.0),
) -> list[Viewpoint]:
    """The four stops ``left, centre, right, top`` around the plant centroid (see module doc)."""
    if not (radius > 0 and math.isfinite(radius)):
        raise ValueError(f"radius must be a positive number, got {radius!r}")
    c = np.asarray(centroid_base_m, dtype=np.float64).reshape(3)
    angles = {"left": (side_angle, 0.0), "centre": (0.0, 0.0), "right": (-side_angle, 0.0), "top": (0.0, top_angle)}
    out = []
    for name in QUARTER_SPHERE_NAMES:
        az, el = angles[name]
        eye = sphere_point(c, np.asarray(towards_robot, float), radius, az, el)
        out.append(Viewpoint(name, look_from(eye, c), c.copy()))
    return out


def random_viewpoints(
    centroid_base_m: np.ndarray,
    n: int,
    rng: np.random.Generator,
    radius_range: tuple[float, float] = (0.3, 0.7),
    azimuth_range: tuple[float, float] = (-math.radians(60.0), math.radians(60.0)),
    elevation_range: tuple[float, float] = (-math.radians(25.0), math.radians(55.0)),
    max_roll: float = math.radians(10.0),
    target_jitter_m: float = 0.08,
    towards_robot: np.ndarray = (-1.0, 0.0, 0.0),
    prefix: str = "rand",
) -> list[Viewpoint]:
    """``n`` random poses on the front hemisphere, named ``{prefix}00, {prefix}01, ...``."""
    c = np.asarray(centroid_base_m, dtype=np.float64).reshape(3)
    out = []
    for i in range(int(n)):
        r = rng.uniform(*radius_range)
        az = rng.uniform(*azimuth_range)
        el = rng.uniform(*elevation_range)
        roll = rng.uniform(-max_roll, max_roll)
        target = c + rng.uniform(-target_jitter_m, target_jitter_m, size=3)
        eye = sphere_point(c, np.asarray(towards_robot, float), r, az, el)
        out.append(Viewpoint(f"{prefix}{i:02d}", look_from(eye, target, roll), target))
    return out


def axes_meeting_point(T_base_cams: Sequence[np.ndarray], min_angle_rad: float = math.radians(10.0)) -> np.ndarray | None:
    """The point nearest to every camera's optical axis (least squares): where the views look
    together, the centre of the plant they survey. None with fewer than two views or when the axes
    are within ``min_angle_rad`` of parallel (no meeting point to speak of)."""
    Ts = [np.asarray(T, float) for T in T_base_cams]
    if len(Ts) < 2:
        return None
    A = np.zeros((3, 3))
    b = np.zeros(3)
    dirs = []
    for T in Ts:
        d = T[:3, 2] / np.linalg.norm(T[:3, 2])
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ T[:3, 3]
        dirs.append(d)
    D = np.stack(dirs)
    spread = max(float(np.arccos(np.clip(D[i] @ D[j], -1.0, 1.0))) for i in range(len(D)) for j in range(i + 1, len(D)))
    if spread < min_angle_rad:
        return None
    x = np.linalg.solve(A, b)
    # the meeting point must lie in front of the cameras
    if any((x - T[:3, 3]) @ d <= 0 for T, d in zip(Ts, dirs)):
        return None
    return x
