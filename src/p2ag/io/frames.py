"""Frame folders: the on-disk format that ``p2ag run`` reads and ``p2ag simulate`` writes.

::

    DIR/camera.json     {"fx", "fy", "cx", "cy", "width", "height",
                         "frames": {"NAME": {"T_base_cam": 4x4 list}}}   ("frames" optional)
    DIR/rgb/NAME.png    (or .jpg / .jpeg) colour image
    DIR/depth/NAME.png  uint16 depth in millimetres, 0 = no reading (folder optional)

Every fault in the folder is an :class:`~p2ag.errors.InputError` naming the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import write_image, write_json
from p2ag.io.jsonfile import read_json
from p2ag.types import CameraIntrinsics, Frame, validate_rigid_transform

try:  # corrupt files are reported by us, in one line: keep OpenCV's own warnings quiet
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
except AttributeError:  # pragma: no cover - older OpenCV builds
    pass

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SCALE_M = 0.001  # one unit of the uint16 depth PNG, in metres


def read_rgb(path: Path) -> np.ndarray:
    """Read a colour image as RGB uint8; grey and RGBA are converted, anything else is an error."""
    if not path.is_file():
        raise InputError("image file not found", path)
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError("cannot be read as an image (corrupt or not an image)", path)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise InputError(f"unsupported image type {img.dtype}", path)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    raise InputError(f"unsupported number of channels: {img.shape[2]}", path)


def read_depth_png(path: Path) -> np.ndarray:
    """Read a uint16 millimetre depth PNG as float32 metres (0 = no reading)."""
    if not path.is_file():
        raise InputError("depth file not found", path)
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError("cannot be read as a depth image (corrupt or not an image)", path)
    if img.ndim != 2:
        raise InputError(f"depth must be a single-channel 16-bit PNG, got {img.shape[2]} channels", path)
    if img.dtype != np.uint16:
        raise InputError(f"depth must be 16-bit (uint16 millimetres), got {img.dtype}", path)
    return img.astype(np.float32) * np.float32(DEPTH_SCALE_M)


def depth_to_png_units(depth_m: np.ndarray) -> np.ndarray:
    """Metres (0/NaN = none) to uint16 millimetres, saturating at 65.535 m."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(d / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)


def read_camera_json(path: Path) -> tuple[CameraIntrinsics, dict[str, np.ndarray]]:
    """Intrinsics and the per-frame ``T_base_cam`` of a camera.json."""
    data = read_json(path, missing="camera file not found (a frame folder needs camera.json)")
    camera = CameraIntrinsics.from_dict(data, source=str(path))
    poses: dict[str, np.ndarray] = {}
    frames = data.get("frames", {}) or {}
    if not isinstance(frames, dict):
        raise InputError('"frames" must be an object {"NAME": {"T_base_cam": 4x4}}', path)
    for name, entry in frames.items():
        if not isinstance(entry, dict):
            raise InputError(f'frames["{name}"] must be an object', path)
        if entry.get("T_base_cam") is not None:
            poses[name] = validate_rigid_transform(entry["T_base_cam"], f'{path} frames["{name}"].T_base_cam')
    return camera, poses


@dataclass
class FrameFolder:
    """A frame folder, checked: names, camera, poses and whether depth is present."""

    root: Path
    camera: CameraIntrinsics
    names: list[str]
    rgb_paths: dict[str, Path]
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    has_depth: bool = False

    @classmethod
    def open(cls, root: str | Path) -> "FrameFolder":
        root = Path(root)
        if not root.is_dir():
            raise InputError("frame folder not found", root)
        camera, poses = read_camera_json(root / "camera.json")
        rgb_dir = root / "rgb"
        if not rgb_dir.is_dir():
            raise InputError("no rgb/ folder (a frame folder holds rgb/NAME.png|jpg)", root)
        rgb_paths: dict[str, Path] = {}
        for p in sorted(rgb_dir.iterdir()):
            if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."):
                if p.stem in rgb_paths:
                    raise InputError(f"two images named '{p.stem}' ({rgb_paths[p.stem].name}, {p.name})", rgb_dir)
                rgb_paths[p.stem] = p
        if not rgb_paths:
            raise InputError("empty folder: no .png or .jpg images", rgb_dir)
        has_depth = (root / "depth").is_dir()
        return cls(root, camera, sorted(rgb_paths), rgb_paths, poses, has_depth)

    def depth_path(self, name: str) -> Path:
        return self.root / "depth" / f"{name}.png"

    def load(self, name: str) -> Frame:
        """Read and check one frame."""
        rgb_path = self.rgb_paths[name]
        rgb = read_rgb(rgb_path)
        h, w = rgb.shape[:2]
        if (w, h) != self.camera.size:
            raise InputError(f"image is {w}x{h} but camera.json says {self.camera.width}x{self.camera.height}", rgb_path)
        depth = None
        if self.has_depth:
            dpath = self.depth_path(name)
            depth = read_depth_png(dpath)
            if depth.shape != (h, w):
                raise InputError(f"depth is {depth.shape[1]}x{depth.shape[0]} but rgb is {w}x{h}", dpath)
        return Frame(rgb=rgb, camera=self.camera, depth_m=depth, T_base_cam=self.poses.get(name), name=name)

    def notes(self) -> list[str]:
        """What ``p2ag run`` says once about the folder (no depth, no poses)."""
        if not self.has_depth:
            return [f"{self.root} has no depth/ folder: 3D fields (depth_m, xyz_*, width_m) will be null"]
        if not self.poses:
            return [f"{self.root / 'camera.json'} has no T_base_cam poses: xyz_base_m will be null"]
        return []

    def extras(self, name: str) -> dict:
        """Fields a frame source adds to a frame's JSON record (none for a folder)."""
        return {}

    def check_all(self) -> None:
        """Load every frame once, so that a bad file fails before any output is written."""
        for name in self.names:
            self.load(name)


class FrameFolderWriter:
    """Write frames in the frame-folder format; camera.json is written by :meth:`close`."""

    def __init__(self, root: str | Path, camera: CameraIntrinsics, write_depth: bool = True):
        self.root = Path(root)
        self.camera = camera
        self.write_depth = write_depth
        self.poses: dict[str, list[list[float]]] = {}
        (self.root / "rgb").mkdir(parents=True, exist_ok=True)
        if write_depth:
            (self.root / "depth").mkdir(parents=True, exist_ok=True)

    def add(self, name: str, rgb: np.ndarray, depth_m: np.ndarray | None = None, T_base_cam: np.ndarray | None = None) -> None:
        write_image(self.root / "rgb" / f"{name}.png", rgb)
        if self.write_depth:
            if depth_m is None:
                raise ValueError("this writer writes depth: pass depth_m")
            write_image(self.root / "depth" / f"{name}.png", depth_to_png_units(depth_m))
        if T_base_cam is not None:
            self.poses[name] = np.asarray(T_base_cam, dtype=float).round(9).tolist()

    def close(self, extra: dict | None = None) -> None:
        data: dict = dict(self.camera.to_dict())
        data["frames"] = {name: {"T_base_cam": T} for name, T in sorted(self.poses.items())}
        if extra:
            data.update(extra)
        write_json(self.root / "camera.json", data)
