"""Intel RealSense cameras, live or played back, as a stream of frames (``pyrealsense2``, optional).

``p2ag run --realsense [SERIAL]`` and ``p2ag run --realsense-file FILE`` share one code path: an
``rs.pipeline`` opened from ``rs.config`` either on a device or, through
``enable_device_from_file``, on a librealsense recording (the ``.db3`` that librealsense 2.55+
and its ``recorder`` write, or the older ROS 1 ``.bag`` of the RealSense Viewer). A recording is
played back in real time, as the camera delivered it, unless ``all_frames`` (then it waits for p2ag).

Stream semantics (:meth:`RealSenseSource.frames`): frames are taken as they arrive; when p2ag is
behind, the older waiting framesets are skipped and only the newest is processed. Each frameset's
colour frame number says how many frames the camera produced, so ``received`` counts them all,
and ``dropped = received - processed`` also covers frames librealsense itself let go.

Depth is aligned to colour by librealsense's own ``rs.align`` (``align="librealsense"``, the
default) or by p2ag's registration (``align="p2ag"``, :mod:`p2ag.geometry.registration`, from the
streams' intrinsics and the depth-to-colour extrinsics); colour (and aligned depth) are then
undistorted as for a bag (:class:`p2ag.io.registration.ColourDepthGeometry`). tests/io/test_realsense.py
checks that the two alignments agree.

:func:`write_recording` writes frames as a librealsense recording with a ``software_device`` and a
``recorder``, no camera needed: the tests and benchmarks record simulated scenes with it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.geometry.distortion import Lens
from p2ag.io.registration import ColourDepthGeometry
from p2ag.jsontypes import JsonObject
from p2ag.types import CameraIntrinsics, Frame

if TYPE_CHECKING:
    import pyrealsense2 as rs

INSTALL_HINT = ("install it with: pip install 'p2ag[realsense]' (pyrealsense2; on Debian/Ubuntu also "
                "apt-get install libusb-1.0-0)")
RECORDING_SUFFIXES = (".db3", ".bag")
COLOUR_FRAME_ID = "camera_color_optical_frame"
ALIGN_MODES = ("librealsense", "p2ag")
NO_FRAME_TIMEOUT_S = 5.0
"""A live camera that sends nothing for this long is taken as gone (unplugged)."""
WAIT_MS = 200
SETTLE_S = 0.3
SYNC_QUEUE = 8


def pyrealsense2():
    """The ``pyrealsense2`` module, or one InputError saying how to install it."""
    try:
        import pyrealsense2 as rs  # noqa: PLC0415 - optional extra
    except ImportError as exc:
        why = "libusb-1.0 is missing" if "libusb" in str(exc) else "it is not installed"
        raise InputError(f"needs pyrealsense2, and {why}: {INSTALL_HINT}", option="realsense") from None
    return rs


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:300] if text else type(exc).__name__


def camera_of(intr: "rs.intrinsics") -> CameraIntrinsics:
    """CameraIntrinsics of an ``rs.intrinsics`` (ppx/ppy: the principal point, pixel centres at integers)."""
    return CameraIntrinsics(fx=float(intr.fx), fy=float(intr.fy), cx=float(intr.ppx), cy=float(intr.ppy),
                            width=int(intr.width), height=int(intr.height))


def lens_of(intr: "rs.intrinsics", where: str) -> Lens | None:
    """The lens of an ``rs.intrinsics``: Brown-Conrady (either way round) is plumb_bob and
    Kannala-Brandt is equidistant, as the RealSense ROS driver publishes them; other models with
    non-zero coefficients are refused."""
    model = str(intr.model).rsplit(".", 1)[-1]
    return Lens.from_model(model, list(intr.coeffs)[:5] if model != "kannala_brandt4" else list(intr.coeffs)[:4], where)


def extrinsics_matrix(ext: "rs.extrinsics") -> np.ndarray:
    """T_to_from of an ``rs.extrinsics`` (its rotation is column-major)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(ext.rotation, dtype=np.float64).reshape(3, 3, order="F")
    T[:3, 3] = np.asarray(ext.translation, dtype=np.float64)
    return T


def _colour_array(frame: Any, rs) -> np.ndarray:
    """RGB uint8 (H, W, 3) of a colour frame in any of the usual formats."""
    data = np.asanyarray(frame.get_data())
    fmt = frame.get_profile().format()
    if fmt == rs.format.rgb8:
        return np.array(data, copy=True)
    if fmt == rs.format.bgr8:
        return cv2.cvtColor(data, cv2.COLOR_BGR2RGB)
    if fmt == rs.format.rgba8:
        return cv2.cvtColor(data, cv2.COLOR_RGBA2RGB)
    if fmt == rs.format.bgra8:
        return cv2.cvtColor(data, cv2.COLOR_BGRA2RGB)
    if fmt == rs.format.yuyv:
        return cv2.cvtColor(data.reshape(data.shape[0], -1, 2), cv2.COLOR_YUV2RGB_YUYV)
    raise InputError(f"colour stream format {fmt} is not supported (rgb8, bgr8, rgba8, bgra8, yuyv)")


@dataclass
class StreamCounts:
    """What ``run.json`` reports of a stream."""

    received: int = 0
    processed: int = 0
    skipped_incomplete: int = 0  # framesets without colour or depth (counted among the dropped)

    @property
    def dropped(self) -> int:
        return max(self.received - self.processed, 0)

    def to_json(self) -> dict[str, int]:
        return {"received": self.received, "processed": self.processed, "dropped": self.dropped}


@dataclass
class RealSenseSource:
    """A RealSense camera or recording, opened and checked; iterate :meth:`frames`.

    Open with :meth:`open_device` or :meth:`open_file`; :meth:`close` stops the pipeline.
    """

    name: str  # what run.json names as the input
    camera: CameraIntrinsics
    depth_camera: CameraIntrinsics
    T_colour_depth: np.ndarray
    depth_scale_m: float
    geometry: ColourDepthGeometry
    device_name: str
    serial: str
    live: bool
    align: str = "librealsense"
    counts: StreamCounts = field(default_factory=StreamCounts)
    _notes: list[str] = field(default_factory=list)
    all_frames: bool = False  # a recording played frame by frame: nothing is skipped
    _ctx: Any = field(default=None, repr=False)
    _device: Any = field(default=None, repr=False)  # the camera, or the recording's playback device
    _chosen: list = field(default_factory=list, repr=False)  # (sensor, profile) of depth and colour
    _open: list = field(default_factory=list, repr=False)
    _started: list = field(default_factory=list, repr=False)
    _sync: Any = field(default=None, repr=False)

    # ------------------------------------------------------------------ opening
    @classmethod
    def open_device(cls, serial: str | None = None, width: int = 640, height: int = 480, fps: int = 30,
                    align: str = "librealsense") -> "RealSenseSource":
        rs = pyrealsense2()
        _check_align(align)
        ctx = rs.context()
        try:
            devices = list(ctx.query_devices())
        except RuntimeError as exc:
            raise InputError(f"cannot list cameras ({_first_line(exc)})", option="realsense") from None
        serials = [d.get_info(rs.camera_info.serial_number) if d.supports(rs.camera_info.serial_number) else "?" for d in devices]
        if not devices:
            raise InputError("no RealSense camera is connected (check the USB cable, and udev rules for non-root users)", option="realsense")
        if serial and serial not in serials:
            raise InputError(f"{serial}: no camera with this serial number (connected: {', '.join(serials)})", option="realsense")
        device = devices[serials.index(serial) if serial else 0]
        name = f"realsense:{serials[devices.index(device)]}"

        def mode(kind, fmt):
            for sensor in device.query_sensors():
                for p in sensor.get_stream_profiles():
                    v = p.as_video_stream_profile() if p.is_video_stream_profile() else None
                    if (v is not None and p.stream_type() == kind and p.format() == fmt and p.fps() == fps
                            and (v.width(), v.height()) == (width, height)):
                        return sensor, p
            raise InputError(f"the camera has no {width}x{height} at {fps} frames/s {str(kind).rsplit('.', 1)[-1]} "
                             "mode (see `width`, `height`, `fps`)", option="realsense", mentions=("width", "height", "fps"))

        return cls._check(rs, ctx, device, [mode(rs.stream.depth, rs.format.z16), mode(rs.stream.color, rs.format.rgb8)], name,
                          live=True, align=align, all_frames=False)

    @classmethod
    def open_file(cls, path: str | Path, align: str = "librealsense", all_frames: bool = False) -> "RealSenseSource":
        rs = pyrealsense2()
        _check_align(align)
        path = Path(path)
        if not path.exists():
            raise InputError("recording not found", path)
        if not path.is_file():
            raise InputError("not a file (a librealsense recording is one .db3 or .bag file)", path)
        if path.suffix.lower() not in RECORDING_SUFFIXES:
            raise InputError(f"not a librealsense recording: expected a .db3 (librealsense 2.55+) or .bag file, got "
                             f"'{path.suffix or 'no suffix'}'", path)
        with open(path, "rb") as fh:
            head = fh.read(16)
        if path.suffix.lower() == ".db3" and not head.startswith(b"SQLite format 3"):
            raise InputError("cannot be read as a librealsense recording: not an SQLite (.db3) file", path)
        if path.suffix.lower() == ".bag" and not head.startswith(b"#ROSBAG V2.0"):
            raise InputError("cannot be read as a librealsense recording: not a ROS 1 bag (.bag) file", path)
        ctx = rs.context()
        try:
            device = ctx.load_device(str(path))
            device.as_playback().set_real_time(not all_frames)
            profiles = [(sensor, p) for sensor in device.query_sensors() for p in sensor.get_stream_profiles()]
        except RuntimeError as exc:
            raise InputError(f"cannot be read as a librealsense recording: {_first_line(exc)}", path) from None
        dev_name = device.get_info(rs.camera_info.name) if device.supports(rs.camera_info.name) else "an unknown device"
        chosen = []
        have = ", ".join(sorted({str(p.stream_type()).rsplit(".", 1)[-1] for _, p in profiles})) or "none"
        for kind, label in ((rs.stream.depth, "depth"), (rs.stream.color, "colour")):
            found = [(sn, p) for sn, p in profiles if p.stream_type() == kind and p.is_video_stream_profile()]
            if not found:
                ctx.unload_device(str(path))
                raise InputError(f"the recording (of {dev_name}) has no {label} stream (it has: {have}); p2ag needs colour and depth",
                                 path)
            chosen.append(found[0])
        return cls._check(rs, ctx, device, chosen, str(path), live=False, align=align, all_frames=all_frames)

    @classmethod
    def _check(cls, rs, ctx, device, chosen: list, name: str, live: bool, align: str, all_frames: bool) -> "RealSenseSource":
        """Intrinsics, lens, extrinsics and depth units of the chosen (depth, colour) profiles, checked."""
        where = name
        try:
            dev_name = device.get_info(rs.camera_info.name) if device.supports(rs.camera_info.name) else "unknown device"
            serial = device.get_info(rs.camera_info.serial_number) if device.supports(rs.camera_info.serial_number) else ""
            (depth_sensor, depth_p), (_, colour_p) = chosen
            depth_p, colour_p = depth_p.as_video_stream_profile(), colour_p.as_video_stream_profile()
            if depth_p.format() != rs.format.z16:
                raise InputError(f"depth stream format {depth_p.format()} is not supported (z16)", where)
            c_intr, d_intr = colour_p.get_intrinsics(), depth_p.get_intrinsics()
            camera, depth_camera = camera_of(c_intr), camera_of(d_intr)
            colour_lens, depth_lens = lens_of(c_intr, f"{where} [colour intrinsics]"), lens_of(d_intr, f"{where} [depth intrinsics]")
            try:
                T = extrinsics_matrix(depth_p.get_extrinsics_to(colour_p))
            except RuntimeError:
                raise InputError(f"{dev_name} has no depth-to-colour extrinsics: depth cannot be aligned", where) from None
            if not (np.all(np.isfinite(T)) and np.linalg.norm(T[:3, 3]) < 1.0):
                raise InputError(f"the depth-to-colour extrinsics are not those of one camera ({T[:3, 3].tolist()} m)", where)
            ds = depth_sensor.as_depth_sensor() if depth_sensor.is_depth_sensor() else None
            scale = float(ds.get_depth_scale()) if ds is not None else 0.001
            if not (np.isfinite(scale) and 0 < scale < 1):
                raise InputError(f"depth units of {scale} m are implausible", where)
        except RuntimeError as exc:
            raise InputError(f"cannot read the streams ({_first_line(exc)})", where) from None
        except InputError:
            if not live:
                ctx.unload_device(name)
            raise
        if align == "p2ag":
            geometry = ColourDepthGeometry(camera, colour_lens, depth_camera, depth_lens)
        else:
            geometry = ColourDepthGeometry(camera, colour_lens)
        notes = [f"{name}: {dev_name}{' ' + serial if serial else ''}, colour {camera.width}x{camera.height}, "
                 f"depth {depth_camera.width}x{depth_camera.height}, aligned by {align}" +
                 ("" if live else ", played back " + ("frame by frame" if all_frames else "in real time"))]
        notes += geometry.notes(name)
        notes.append(f"{name}: no robot pose comes with a RealSense stream: xyz_base_m is null")
        return cls(name, camera, depth_camera, T, scale, geometry, dev_name, serial, live, align, StreamCounts(), _notes=notes,
                   all_frames=all_frames, _ctx=ctx, _device=device, _chosen=chosen)

    # ------------------------------------------------------------------ reading
    def notes(self) -> list[str]:
        return list(self._notes)

    def frames(self, max_frames: int | None = None, duration_s: float | None = None) -> Iterator[tuple[Frame, JsonObject]]:
        """Frames as they arrive, the newest when p2ag is behind (the rest counted as dropped),
        until the recording ends, ``max_frames`` were yielded or ``duration_s`` passed.

        Both sensors stream into one ``rs.syncer`` (librealsense pairs depth and colour by time);
        a recording played ``all_frames`` waits for p2ag instead. A camera that fails or goes silent
        mid-run raises InputError (what was processed stays)."""
        rs = pyrealsense2()
        aligner = rs.align(rs.stream.color) if self.align == "librealsense" else None
        sync = self._sync = rs.syncer(SYNC_QUEUE)
        playback = None if self.live else self._device.as_playback()
        by_sensor: dict[Any, list] = {}
        for sensor, p in self._chosen:
            by_sensor.setdefault(sensor, []).append(p)
        try:
            if playback is not None:
                playback.set_real_time(not self.all_frames)
                playback.pause()  # both sensors start before the recording plays
            for sensor, profiles in by_sensor.items():
                sensor.open(profiles if len(profiles) > 1 else profiles[0])
                self._open.append(sensor)
                sensor.start(sync)
                self._started.append(sensor)
            if playback is not None:
                playback.resume()
        except RuntimeError as exc:
            self.close()
            raise InputError(f"cannot start streaming ({_first_line(exc)})", self.name) from None
        start = time.monotonic()
        yielded = 0
        silent_since = None
        last_number: int | None = None
        while max_frames is None or yielded < max_frames:
            if duration_s is not None and time.monotonic() - start >= duration_s:
                return
            try:
                ok, fs = sync.try_wait_for_frames(WAIT_MS)
                if ok and not self.all_frames:
                    while True:  # behind: take the newest waiting frameset (the others are counted as dropped)
                        newer = sync.poll_for_frames()
                        if not newer:
                            break
                        fs = newer
            except RuntimeError as exc:
                raise InputError(f"the camera stopped delivering frames ({_first_line(exc)}); the output so far is kept, "
                                 "marked incomplete", self.name) from None
            if not ok:
                if playback is not None and playback.current_status() == rs.playback_status.stopped:
                    return
                silent_since = silent_since or time.monotonic()
                if time.monotonic() - silent_since > NO_FRAME_TIMEOUT_S:
                    what = "camera sent no frame" if self.live else "recording delivered no frame"
                    raise InputError(f"the {what} for {NO_FRAME_TIMEOUT_S:g} s (unplugged?); the output so far is kept, "
                                     "marked incomplete", self.name)
                continue
            silent_since = None
            colour, depth = fs.get_color_frame(), fs.get_depth_frame()
            if colour:  # colour frame numbers say how many frames the camera made, those lost before us too
                number = int(colour.get_frame_number())
                self.counts.received += 1 if last_number is None or number <= last_number else number - last_number
                last_number = number
            if not colour or not depth:  # the syncer's first sets, before it has seen both streams: dropped
                self.counts.skipped_incomplete += 1
                continue
            try:
                frame, extras = self._to_frame(fs, colour, depth, aligner, rs, yielded)
            except RuntimeError as exc:
                raise InputError(f"a frame cannot be read ({_first_line(exc)}); the output so far is kept, marked incomplete",
                                 self.name) from None
            del fs, colour, depth
            yielded += 1
            yield frame, extras

    def _to_frame(self, fs, colour, depth, aligner, rs, index: int) -> tuple[Frame, dict[str, Any]]:
        rgb = _colour_array(colour, rs)
        if (rgb.shape[1], rgb.shape[0]) != self.camera.size:
            raise InputError(f"colour frame is {rgb.shape[1]}x{rgb.shape[0]} but the stream says "
                             f"{self.camera.width}x{self.camera.height}", self.name)
        if aligner is not None:
            depth = aligner.process(fs).get_depth_frame()
        raw = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(self.depth_scale_m)
        depth_m = self.geometry.depth(raw, self.T_colour_depth if self.geometry.registers else None)
        name = f"{index:06d}"
        stamp_ns = int(round(float(colour.get_timestamp()) * 1e6))
        extras = {"stamp_ns": stamp_ns, "frame_id": COLOUR_FRAME_ID, "frame_number": int(colour.get_frame_number())}
        return Frame(rgb=self.geometry.rgb(rgb), camera=self.camera, depth_m=depth_m, T_base_cam=None, name=name), extras

    def close(self) -> None:
        """Stop and close the sensors (and unload a recording)."""
        import threading

        done = threading.Event()

        def drain() -> None:  # a playback held back by a full syncer (all_frames) would never let stop() return
            while not done.is_set():
                try:
                    self._sync.poll_for_frames()
                except RuntimeError:
                    pass
                time.sleep(0.002)

        drainer = threading.Thread(target=drain, daemon=True) if self._sync is not None else None
        if drainer is not None:
            drainer.start()
        for sensor in self._started:
            try:
                sensor.stop()
            except RuntimeError:
                pass
        done.set()
        if drainer is not None:
            drainer.join(1.0)
        self._sync = None
        for sensor in self._open:
            try:
                sensor.close()
            except RuntimeError:
                pass
        self._started, self._open = [], []
        # the sensors' and the device's wrappers go here, while the recording is still loaded, rather than whenever
        # this source is freed (a make test run under load once crashed natively just after run_realsense returned)
        self._chosen, self._device = [], None
        if not self.live and self._ctx is not None:
            try:
                self._ctx.unload_device(self.name)
            except RuntimeError:
                pass
            self._ctx = None


def _check_align(align: str) -> None:
    if align not in ALIGN_MODES:
        raise InputError(f"must be {' or '.join(ALIGN_MODES)}, got {align!r}", option="align")


# ----------------------------------------------------------------------------- recording without a camera
def _intrinsics(rs, cam: CameraIntrinsics, model, coeffs=(0.0, 0.0, 0.0, 0.0, 0.0)):
    intr = rs.intrinsics()
    intr.width, intr.height = int(cam.width), int(cam.height)
    intr.fx, intr.fy, intr.ppx, intr.ppy = float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy)
    intr.model = model
    intr.coeffs = [float(c) for c in coeffs]
    return intr


def write_recording(path: str | Path, frames: Iterable[tuple[np.ndarray, np.ndarray]], camera: CameraIntrinsics,
                    depth_camera: CameraIntrinsics, T_colour_depth: np.ndarray, fps: int = 30, depth_scale_m: float = 0.001,
                    name: str = "p2ag simulated D435", serial: str = "000000000001", pace: bool = True,
                    colour_stream: bool = True, depth_stream: bool = True) -> Path:
    """Record ``(rgb, depth_m)`` pairs (depth in the depth camera's own frame and size) as a
    librealsense ``.db3`` recording of a software device: colour rgb8 and depth z16 at ``fps``, the
    depth-to-colour extrinsics ``T_colour_depth`` and the depth units. ``pace`` sleeps 1/fps between
    frames, so that real-time playback runs at ``fps`` (the recorder stamps by arrival)."""
    rs = pyrealsense2()
    path = Path(path)
    if path.suffix != ".db3":
        raise ValueError("librealsense records .db3 files")
    dev = rs.software_device()
    depth_s, colour_s = dev.add_sensor("Stereo Module"), dev.add_sensor("RGB Camera")
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = (
        rs.stream.depth, 0, 0, int(depth_camera.width), int(depth_camera.height), fps, 2, rs.format.z16)
    vs.intrinsics = _intrinsics(rs, depth_camera, rs.distortion.brown_conrady)
    cs = rs.video_stream()
    cs.type, cs.index, cs.uid, cs.width, cs.height, cs.fps, cs.bpp, cs.fmt = (
        rs.stream.color, 0, 1, int(camera.width), int(camera.height), fps, 3, rs.format.rgb8)
    cs.intrinsics = _intrinsics(rs, camera, rs.distortion.inverse_brown_conrady)
    dp, cp = depth_s.add_video_stream(vs), colour_s.add_video_stream(cs)
    depth_s.add_read_only_option(rs.option.depth_units, float(depth_scale_m))
    ext = rs.extrinsics()
    T = np.asarray(T_colour_depth, dtype=np.float64)
    ext.rotation = [float(x) for x in T[:3, :3].reshape(-1, order="F")]
    ext.translation = [float(x) for x in T[:3, 3]]
    dp.register_extrinsics_to(cp, ext)
    dev.register_info(rs.camera_info.name, name)
    dev.register_info(rs.camera_info.serial_number, serial)
    dev.register_info(rs.camera_info.product_line, "D400")
    recorder = rs.recorder(str(path), dev, False)  # uncompressed: colour not JPEG-coded, depth exact
    sensors = [(s, p) for s, p, on in ((depth_s, dp, depth_stream), (colour_s, cp, colour_stream)) if on]
    sync = rs.syncer()
    for s, p in sensors:
        s.open(p)
        s.start(sync)
    time.sleep(SETTLE_S)  # frames pushed at once after start are not all recorded
    try:
        for i, (rgb, depth_m) in enumerate(frames):
            ts = i * 1000.0 / fps
            z = np.clip(np.rint(np.nan_to_num(depth_m, nan=0.0) / depth_scale_m), 0, 65535).astype(np.uint16)
            for s, p, pixels, bpp in ((depth_s, dp, z, 2), (colour_s, cp, np.ascontiguousarray(rgb, dtype=np.uint8), 3)):
                if (s, p) not in sensors:
                    continue
                f = rs.software_video_frame()
                f.pixels, f.stride, f.bpp, f.timestamp = pixels, pixels.shape[1] * bpp, bpp, ts
                f.domain, f.frame_number, f.profile = rs.timestamp_domain.hardware_clock, i, p.as_video_stream_profile()
                s.on_video_frame(f)
            if pace:
                time.sleep(1.0 / fps)
        time.sleep(SETTLE_S)
    finally:
        for s, _ in sensors:
            s.stop()
            s.close()
        del recorder
    return path
