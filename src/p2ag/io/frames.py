"""Frame folders: the on-disk format that ``p2ag run`` reads and ``p2ag simulate`` writes.

::

    DIR/camera.json     {"fx", "fy", "cx", "cy", "width", "height",
                         "frames": {"NAME": {"T_base_cam": 4x4 list}}}   ("frames" optional)
    DIR/rgb/NAME.png    (or .jpg / .jpeg) colour image
    DIR/depth/NAME.png  uint16 depth in millimetres, 0 = no reading (folder optional)

Every fault in the folder is an :class:`~p2ag.errors.InputError` naming the file.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import write_image, write_json
from p2ag.io.jsonfile import check_regular_file, read_json
from p2ag.types import CameraIntrinsics, Frame, validate_rigid_transform

try:  # corrupt files are reported by us, in one line: keep OpenCV's own warnings quiet
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
except AttributeError:  # pragma: no cover - older OpenCV builds
    pass

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SCALE_M = 0.001  # one unit of the uint16 depth PNG, in metres


MAX_PIXELS = 100_000_000
"""The largest image (width x height) any command decodes: checked in the file's header first."""

IMAGE_FORMATS = ("PNG", "JPEG", "MPO")  # MPO: a JPEG with extra frames (some phone cameras)


@contextmanager
def captured_stderr_fd() -> Iterator[list[str]]:
    """Capture what C libraries (libpng, libjpeg) write to file descriptor 2 inside the block.

    The yielded list receives the captured text when the block ends, so those lines never reach
    the user; the caller turns them into our own one line when they matter.
    """
    captured: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no usable fd 2: nothing to capture
        yield captured
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            captured.append(tmp.read(4096).decode("utf-8", "replace"))


def _article(what: str) -> str:
    return ("an " if what[0] in "aeiou" else "a ") + (what if what != "depth" else "depth image")


def _first_line(text: str) -> str:
    """The first non-empty line a codec printed, without its own "libpng error:" prefix."""
    for line in text.splitlines():
        line = " ".join(line.split())
        for prefix in ("libpng error:", "libpng warning:"):
            if line.startswith(prefix):
                line = line[len(prefix):].strip()
        if line:
            return line[:100]
    return ""


def image_header(path: Path, what: str = "image", max_pixels: int = MAX_PIXELS) -> tuple[str, int, int]:
    """``(format, width, height)`` from the file's header, without decoding the pixels.

    The file must be a regular file holding a PNG or JPEG of at most ``max_pixels`` pixels.
    """
    from PIL import Image

    check_regular_file(path, f"{what} file not found", what)
    limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # our own cap below; Pillow's would warn on stderr
    try:
        with Image.open(path) as im:  # lazy: reads the header only
            fmt, (w, h) = str(im.format), im.size
    except Exception:  # noqa: BLE001 - Pillow raises many types for bad headers
        raise InputError(f"cannot be read as {_article(what)} (corrupt or not a PNG/JPEG)", path) from None
    finally:
        Image.MAX_IMAGE_PIXELS = limit
    if fmt not in IMAGE_FORMATS:
        raise InputError(f"not a PNG or JPEG {what} (the file holds {fmt})", path)
    if w < 1 or h < 1 or w * h > max_pixels:
        raise InputError(f"{what} declares {w}x{h} pixels, more than the {max_pixels} allowed", path)
    return fmt, w, h


def _decode(path: Path, what: str, allow_corrupt_jpeg: bool, expect_size: tuple[int, int] | None,
            expected_by: str = "camera.json says", png_only: bool = False) -> np.ndarray:
    """Header check, then decode with OpenCV; libpng/libjpeg messages become one InputError."""
    fmt, w, h = image_header(path, what)
    if png_only and fmt != "PNG":
        raise InputError(f"{what} must be a single-channel 16-bit PNG, the file holds {fmt}", path)
    if expect_size is not None and (w, h) != tuple(expect_size):
        raise InputError(f"{what} is {w}x{h} but {expected_by} {expect_size[0]}x{expect_size[1]}", path)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"{what} cannot be read ({exc.strerror or exc})", path) from None
    with captured_stderr_fd() as messages:
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    said = _first_line("".join(messages))
    codec = "libjpeg" if fmt != "PNG" else "libpng"
    if img is None:
        detail = f" ({codec}: {said})" if said else ""
        raise InputError(f"cannot be read as {_article(what)} (corrupt or not an image){detail}", path)
    if said and fmt != "PNG" and not allow_corrupt_jpeg:
        raise InputError(f"corrupt JPEG data ({codec}: {said}); pass `allow_corrupt_jpeg` to accept it", path, mentions=("allow_corrupt_jpeg",))
    if img.shape[1] != w or img.shape[0] != h:
        raise InputError(f"{what} decodes to {img.shape[1]}x{img.shape[0]} but its header says {w}x{h}", path)
    return img


def read_rgb(path: Path, allow_corrupt_jpeg: bool = False, expect_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a colour image as RGB uint8; grey and RGBA are converted, anything else is an error.

    ``expect_size`` (width, height), when given, is checked against the header before decoding.
    A JPEG whose decoder reports corrupt data is an error unless ``allow_corrupt_jpeg``.
    """
    img = _decode(Path(path), "image", allow_corrupt_jpeg, expect_size)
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


def read_depth_png(path: Path, expect_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a uint16 millimetre depth PNG as float32 metres (0 = no reading)."""
    img = _decode(Path(path), "depth", False, expect_size, expected_by="rgb is", png_only=True)
    if img.ndim != 2:
        raise InputError(f"depth must be a single-channel 16-bit PNG, got {img.shape[2]} channels", path)
    if img.dtype != np.uint16:
        raise InputError(f"depth must be 16-bit (uint16 millimetres), got {img.dtype}", path)
    return img.astype(np.float32) * np.float32(DEPTH_SCALE_M)


def depth_to_png_units(depth_m: np.ndarray) -> np.ndarray:
    """Metres (0/NaN = none) to uint16 millimetres, saturating at 65.535 m."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(d / DEPTH_SCALE_M), 0, 65535).astype(np.uint16)


FOCAL_RANGE = (0.02, 200.0)  # focal length in pixels, as a multiple of the image's longer side
"""Plausible pinhole focal lengths: about 175 degrees down to 0.3 degrees of field of view."""


def check_camera_plausible(camera: CameraIntrinsics, source: str | Path) -> None:
    """Intrinsics of a real image: size within :data:`MAX_PIXELS`, focal length and principal
    point in pixels of the image (principal point within one image size of the image)."""
    w, h = camera.size
    if w * h > MAX_PIXELS:
        raise InputError(f"camera size {w}x{h} is more than the {MAX_PIXELS} pixels allowed", source)
    side = max(w, h)
    lo, hi = FOCAL_RANGE[0] * side, FOCAL_RANGE[1] * side
    for name in ("fx", "fy"):
        f = getattr(camera, name)
        if not lo <= f <= hi:
            raise InputError(f"camera intrinsic '{name}' = {f:g} px is implausible for a {w}x{h} image "
                             f"(expected {lo:g}..{hi:g})", source)
    for name, size in (("cx", w), ("cy", h)):
        c = getattr(camera, name)
        if not -size <= c <= 2 * size:
            raise InputError(f"camera intrinsic '{name}' = {c:g} px is implausible for a {w}x{h} image "
                             f"(expected {-size}..{2 * size})", source)


def read_camera_json(path: Path) -> tuple[CameraIntrinsics, dict[str, np.ndarray]]:
    """Intrinsics and the per-frame ``T_base_cam`` of a camera.json (checked: see
    :func:`check_camera_plausible` and :func:`p2ag.types.validate_rigid_transform`)."""
    data = read_json(path, missing="camera file not found (a frame folder needs camera.json)")
    camera = CameraIntrinsics.from_dict(data, source=str(path))
    check_camera_plausible(camera, path)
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
    allow_corrupt_jpeg: bool = False

    @classmethod
    def open(cls, root: str | Path, allow_corrupt_jpeg: bool = False) -> "FrameFolder":
        """Check the folder's layout and camera.json; every image entry must be a regular file."""
        root = Path(root)
        if not root.is_dir():
            raise InputError("frame folder not found", root)
        camera, poses = read_camera_json(root / "camera.json")
        rgb_dir = root / "rgb"
        if (rgb_dir.exists() or rgb_dir.is_symlink()) and not rgb_dir.is_dir():
            raise InputError("rgb/ exists but is not a folder", rgb_dir)
        if not rgb_dir.is_dir():
            raise InputError("no rgb/ folder (a frame folder holds rgb/NAME.png|jpg)", root)
        rgb_paths: dict[str, Path] = {}
        try:
            entries = sorted(rgb_dir.iterdir())
        except OSError as exc:
            raise InputError(f"cannot be listed ({exc.strerror or exc})", rgb_dir) from None
        for p in entries:
            if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."):
                check_regular_file(p, "image file not found", "image")
                try:
                    p.stem.encode("utf-8")
                except UnicodeEncodeError:
                    raise InputError(f"file name {p.name!r} is not valid UTF-8 (its frame name could not be written to JSON)",
                                     rgb_dir) from None
                if p.stem in rgb_paths:
                    raise InputError(f"two images named '{p.stem}' ({rgb_paths[p.stem].name}, {p.name})", rgb_dir)
                rgb_paths[p.stem] = p
        if not rgb_paths:
            raise InputError("empty folder: no .png or .jpg images", rgb_dir)
        depth_dir = root / "depth"
        if (depth_dir.exists() or depth_dir.is_symlink()) and not depth_dir.is_dir():
            raise InputError("depth/ exists but is not a folder", depth_dir)
        has_depth = depth_dir.is_dir()
        return cls(root, camera, sorted(rgb_paths), rgb_paths, poses, has_depth, allow_corrupt_jpeg)

    def depth_path(self, name: str) -> Path:
        return self.root / "depth" / f"{name}.png"

    def load(self, name: str) -> Frame:
        """Read and check one frame."""
        rgb_path = self.rgb_paths[name]
        rgb = read_rgb(rgb_path, self.allow_corrupt_jpeg, expect_size=self.camera.size)
        depth = read_depth_png(self.depth_path(name), expect_size=self.camera.size) if self.has_depth else None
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
