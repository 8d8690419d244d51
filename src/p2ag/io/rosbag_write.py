"""Write ROS 2 bags (MCAP storage, ``rosbags``): p2ag's detections, and frames as a RealSense recording.

- :class:`DetectionBagWriter` is ``p2ag run --out-bag DIR``: per frame, stamped with its input stamp,
  ``/p2ag/detections_3d`` (``vision_msgs/msg/Detection3DArray``, base frame when ``T_base_cam`` is
  known, else the camera frame), ``/p2ag/detections_2d`` (``Detection2DArray``), ``/p2ag/markers``
  (``visualization_msgs/msg/MarkerArray``: a sphere coloured by ripeness and a text label per fruit)
  and ``/p2ag/overlay`` (``sensor_msgs/msg/Image`` rgb8).
- :func:`write_frames_bag` writes frames the way a RealSense on an arm is recorded
  (``/camera/color/image_raw``, ``/camera/aligned_depth_to_color/image_raw``,
  ``/camera/color/camera_info``, ``/tf``, ``/tf_static``); ``p2ag simulate --bag`` uses it.

A bag folder is written under a hidden temporary name beside ``DIR`` and renamed at the end, so a
failed run leaves nothing. The message definitions (vision_msgs included) are embedded in the MCAP.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import AtomicOutput
from p2ag.geometry.transforms import invert_transform, matrix_to_quat_xyzw
from p2ag.io.overlay import LABEL_COLOURS
from p2ag.io.ros_msgs import RosMessage, typestore
from p2ag.jsontypes import JsonValue
from p2ag.types import CameraIntrinsics, Frame, FruitObservation

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

RGB_TOPIC = "/camera/color/image_raw"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
CAMERA_INFO_TOPIC = "/camera/color/camera_info"
OPTICAL_FRAME = "camera_color_optical_frame"
CAMERA_LINK = "camera_link"
# camera_link (x forward, y left, z up, REP 103) -> optical frame (x right, y down, z forward)
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
FIRST_STAMP_NS = 1_700_000_000 * 1_000_000_000  # stamps of bags written from frames without stamps
DEFAULT_FRUIT_SIZE_M = 0.06


def check_new_bag_path(out: Path, option: str = "out_bag") -> None:
    """A bag folder is only ever created new: fail before any work when it cannot be."""
    out = Path(out)
    if out.exists():
        raise InputError("already exists (a bag is written to a new folder)", out, option=option)
    if not out.absolute().parent.is_dir():
        raise InputError("parent folder does not exist", out.absolute().parent, option=option)


class BagWriter(AtomicOutput):
    """An MCAP (or sqlite3) rosbag2 folder written atomically; use as a context manager."""

    def __init__(self, out: str | Path, storage: str = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.out = Path(out)
        check_new_bag_path(self.out)
        self.ts = typestore()
        self._tmp = self.out.absolute().parent / f".{self.out.name}.tmp-{uuid.uuid4().hex[:8]}"
        self._tmp.mkdir()
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        self._writer = Writer(self._tmp / self.out.name, version=9, storage_plugin=plugin)
        self._writer.open()
        self._conns: dict[str, Any] = {}

    def write(self, topic: str, msg: RosMessage, stamp_ns: int) -> None:
        msgtype = msg.__msgtype__
        conn = self._conns.get(topic)
        if conn is None:
            qos = [_latched_qos()] if topic == "/tf_static" else []  # so that `ros2 bag play` serves it to late subscribers
            conn = self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self.ts, offered_qos_profiles=qos)
        self._writer.write(conn, int(stamp_ns), self.ts.serialize_cdr(msg, msgtype))

    def close(self) -> None:
        self._writer.close()
        os.replace(self._tmp / self.out.name, self.out)
        shutil.rmtree(self._tmp, ignore_errors=True)

    def abort(self) -> None:
        try:
            self._writer.close()
        except Exception:  # noqa: BLE001 - the folder is removed anyway
            pass
        shutil.rmtree(self._tmp, ignore_errors=True)


def _latched_qos():
    """Reliable, transient-local, keep-last-1: the QoS of /tf_static publishers."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


# ----------------------------------------------------------------------------- message builders
class Msgs:
    """Builders of the few ROS messages p2ag writes, from one type store."""

    def __init__(self, ts: "Typestore | None" = None):
        self.ts = ts or typestore()
        self.T = self.ts.types

    def header(self, stamp_ns: int, frame_id: str):
        t = self.T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
        return self.T["std_msgs/msg/Header"](stamp=t, frame_id=frame_id)

    def pose(self, xyz: Sequence[float], quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)):
        p = self.T["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
        q = self.T["geometry_msgs/msg/Quaternion"](x=float(quat_xyzw[0]), y=float(quat_xyzw[1]), z=float(quat_xyzw[2]), w=float(quat_xyzw[3]))
        return self.T["geometry_msgs/msg/Pose"](position=p, orientation=q)

    def vector3(self, x: float, y: float, z: float):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def image(self, stamp_ns: int, frame_id: str, array: np.ndarray, encoding: str):
        a = np.ascontiguousarray(array)
        h, w = a.shape[:2]
        data = a.view(np.uint8).reshape(-1)
        return self.T["sensor_msgs/msg/Image"](header=self.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                                              is_bigendian=0, step=int(data.size // h), data=data)

    def compressed(self, stamp_ns: int, frame_id: str, rgb: np.ndarray, fmt: str):
        ok, buf = cv2.imencode(f".{fmt}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise OSError(f"could not encode a {fmt} image")
        return self.T["sensor_msgs/msg/CompressedImage"](header=self.header(stamp_ns, frame_id), format=fmt,
                                                        data=np.frombuffer(buf.tobytes(), np.uint8))

    def camera_info(self, stamp_ns: int, frame_id: str, cam: CameraIntrinsics):
        K = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], dtype=np.float64)
        P = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return self.T["sensor_msgs/msg/CameraInfo"](header=self.header(stamp_ns, frame_id), height=int(cam.height), width=int(cam.width),
                                                   distortion_model="plumb_bob", d=np.zeros(5), k=K, r=np.eye(3).reshape(-1), p=P,
                                                   binning_x=0, binning_y=0, roi=roi)

    def tf(self, transforms: Sequence[tuple[str, str, int, np.ndarray]]):
        """TFMessage of (parent, child, stamp_ns, T_parent_child)."""
        out = []
        for parent, child, stamp, T in transforms:
            t, q = T[:3, 3], matrix_to_quat_xyzw(T[:3, :3])
            tr = self.T["geometry_msgs/msg/Transform"](translation=self.vector3(*t),
                                                      rotation=self.T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
            out.append(self.T["geometry_msgs/msg/TransformStamped"](header=self.header(stamp, parent), child_frame_id=child, transform=tr))
        return self.T["tf2_msgs/msg/TFMessage"](transforms=out)

    def hypothesis(self, obs: FruitObservation, xyz: Sequence[float] | None):
        T = self.T
        label = obs.label or "tomato"
        score = float((obs.label_probs or {}).get(obs.label, obs.score)) if obs.label else float(obs.score)
        pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(xyz if xyz is not None else (0.0, 0.0, 0.0)), covariance=np.zeros(36))
        return T["vision_msgs/msg/ObjectHypothesisWithPose"](hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=label, score=score), pose=pose)

    def marker(self, header, ns: str, mid: int, kind: int, action: int, xyz=(0.0, 0.0, 0.0), scale=(0.0, 0.0, 0.0),
               rgba=(1.0, 1.0, 1.0, 1.0), text: str = ""):
        T = self.T
        texture = T["sensor_msgs/msg/CompressedImage"](header=self.header(0, ""), format="", data=np.zeros(0, np.uint8))
        mesh = T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8))
        return T["visualization_msgs/msg/Marker"](
            header=header, ns=ns, id=int(mid), type=kind, action=action, pose=self.pose(xyz), scale=self.vector3(*scale),
            color=T["std_msgs/msg/ColorRGBA"](r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3])),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[], colors=[],
            texture_resource="", texture=texture, uv_coordinates=[], text=text, mesh_resource="", mesh_file=mesh,
            mesh_use_embedded_materials=False)


# ----------------------------------------------------------------------------- detections
class DetectionBagWriter(AtomicOutput):
    """``--out-bag``: the four p2ag topics per frame (see the module docs and docs/FORMATS.md)."""

    def __init__(self, out: str | Path, base_frame: str = "base_link"):
        self.bag = BagWriter(out)
        self.m = Msgs(self.bag.ts)
        self.base_frame = base_frame
        self.count = 0

    def add(self, frame: Frame, observations: list[FruitObservation], overlay_rgb: np.ndarray | None,
            extras: Mapping[str, JsonValue] | None = None) -> None:
        extras = extras or {}
        stamp = int(extras.get("stamp_ns", FIRST_STAMP_NS + self.count * 100_000_000))
        cam_frame = str(extras.get("frame_id") or "camera")
        self.count += 1
        m, T = self.m, self.m.T
        in_base = frame.T_base_cam is not None
        frame3d = self.base_frame if in_base else cam_frame
        h3, h2 = m.header(stamp, frame3d), m.header(stamp, cam_frame)
        det3, det2 = [], []
        markers = [m.marker(h3, "", 0, 2, 3)]  # DELETEALL: each array replaces the previous frame's
        for obs in observations:
            xyz = obs.xyz_base_m if in_base else obs.xyz_camera_m
            size = float(obs.width_m) if obs.width_m else DEFAULT_FRUIT_SIZE_M
            x1, y1, x2, y2 = (float(v) for v in obs.bbox_xyxy)
            center2 = T["vision_msgs/msg/Pose2D"](position=T["vision_msgs/msg/Point2D"](x=(x1 + x2 - 1) / 2, y=(y1 + y2 - 1) / 2), theta=0.0)
            det2.append(T["vision_msgs/msg/Detection2D"](header=h2, results=[m.hypothesis(obs, obs.xyz_camera_m)],
                                                        bbox=T["vision_msgs/msg/BoundingBox2D"](center=center2, size_x=x2 - x1, size_y=y2 - y1),
                                                        id=str(obs.id)))
            if xyz is None:
                continue
            bbox = T["vision_msgs/msg/BoundingBox3D"](center=m.pose(xyz), size=m.vector3(size, size, size))
            det3.append(T["vision_msgs/msg/Detection3D"](header=h3, results=[m.hypothesis(obs, xyz)], bbox=bbox, id=str(obs.id)))
            rgb = np.asarray(LABEL_COLOURS.get(obs.label or "", (200, 200, 200)), dtype=float) / 255.0
            markers.append(m.marker(h3, "p2ag/fruit", obs.id, 2, 0, xyz, (size, size, size), (*rgb, 0.8)))
            up = np.array([0.0, 0.0, 1.0]) if in_base else np.array([0.0, -1.0, 0.0])
            caption = obs.label or "tomato"
            if obs.label and obs.label_probs:
                caption += f" {obs.label_probs.get(obs.label, 0.0):.2f}"
            markers.append(m.marker(h3, "p2ag/label", obs.id, 9, 0, np.asarray(xyz) + up * (size / 2 + 0.02), (0.0, 0.0, 0.02),
                                    (1.0, 1.0, 1.0, 1.0), caption))
        self.bag.write("/p2ag/detections_3d", T["vision_msgs/msg/Detection3DArray"](header=h3, detections=det3), stamp)
        self.bag.write("/p2ag/detections_2d", T["vision_msgs/msg/Detection2DArray"](header=h2, detections=det2), stamp)
        self.bag.write("/p2ag/markers", T["visualization_msgs/msg/MarkerArray"](markers=markers), stamp)
        if overlay_rgb is not None:
            self.bag.write("/p2ag/overlay", m.image(stamp, cam_frame, overlay_rgb, "rgb8"), stamp)

    def close(self) -> None:
        self.bag.close()

    def abort(self) -> None:
        self.bag.abort()


# ----------------------------------------------------------------------------- frames as a recording
def write_frames_bag(frames: Iterable[Frame], out: str | Path, stamps_ns: Sequence[int] | None = None,
                     rgb_encoding: str = "rgb8", depth_encoding: str = "16UC1", storage: str = "mcap",
                     depth_stamp_offsets_ns: Sequence[int] | None = None, base_frame: str = "base_link",
                     tf_hold_ns: int = 200_000_000) -> Path:
    """Write frames (any iterable, streamed) as a RealSense-on-an-arm recording (topics in the module docs).

    Stamps default to one frame a second. ``rgb_encoding``: rgb8, bgr8, rgba8, bgra8, or jpeg/png (a
    CompressedImage on ``.../compressed``); ``depth_encoding``: 16UC1 (mm) or 32FC1 (m). TF:
    ``base_frame -> camera_link`` on ``/tf`` at each stamp and ``tf_hold_ns`` before and after it
    (the arm holds still while it looks), and the fixed ``camera_link -> camera_color_optical_frame``
    on ``/tf_static``.
    """
    if rgb_encoding not in ("rgb8", "bgr8", "rgba8", "bgra8", "jpeg", "png") or depth_encoding not in ("16UC1", "32FC1"):
        raise ValueError(f"unknown encoding {rgb_encoding!r} / {depth_encoding!r}")
    out = Path(out)
    T_link_opt = np.eye(4)
    T_link_opt[:3, :3] = R_LINK_OPTICAL
    T_opt_link = invert_transform(T_link_opt)
    rgb_topic = RGB_TOPIC + "/compressed" if rgb_encoding in ("jpeg", "png") else RGB_TOPIC
    with BagWriter(out, storage=storage) as bag:
        m = Msgs(bag.ts)
        for i, f in enumerate(frames):
            stamp = int(stamps_ns[i]) if stamps_ns is not None else FIRST_STAMP_NS + i * 1_000_000_000
            if i == 0:
                bag.write("/tf_static", m.tf([(CAMERA_LINK, OPTICAL_FRAME, stamp, T_link_opt)]), stamp)
            if f.T_base_cam is not None:
                T_base_link = f.T_base_cam @ T_opt_link
                for dt in (-tf_hold_ns, 0, tf_hold_ns):
                    bag.write("/tf", m.tf([(base_frame, CAMERA_LINK, stamp + dt, T_base_link)]), stamp + dt)
            bag.write(CAMERA_INFO_TOPIC, m.camera_info(stamp, OPTICAL_FRAME, f.camera), stamp)
            if rgb_encoding in ("jpeg", "png"):
                bag.write(rgb_topic, m.compressed(stamp, OPTICAL_FRAME, f.rgb, rgb_encoding), stamp)
            else:
                bag.write(rgb_topic, m.image(stamp, OPTICAL_FRAME, _colour_array(f.rgb, rgb_encoding), rgb_encoding), stamp)
            if f.depth_m is not None:
                d = np.nan_to_num(f.depth_m, nan=0.0)
                arr = np.clip(np.rint(d * 1000.0), 0, 65535).astype("<u2") if depth_encoding == "16UC1" else d.astype("<f4")
                dstamp = stamp + (int(depth_stamp_offsets_ns[i]) if depth_stamp_offsets_ns is not None else 0)
                bag.write(DEPTH_TOPIC, m.image(dstamp, OPTICAL_FRAME, arr, depth_encoding), dstamp)
    return out


def _colour_array(rgb: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "rgb8":
        return rgb
    if encoding == "bgr8":
        return rgb[..., ::-1]
    alpha = np.full(rgb.shape[:2] + (1,), 255, np.uint8)
    if encoding == "rgba8":
        return np.concatenate([rgb, alpha], axis=2)
    if encoding == "bgra8":
        return np.concatenate([rgb[..., ::-1], alpha], axis=2)
    raise ValueError(f"unknown colour encoding {encoding!r}")


def write_frame_folder_bag(frames_dir: str | Path, out: str | Path, names: Sequence[str] | None = None,
                           stamps_ns: Sequence[int] | None = None, rgb_encoding: str = "rgb8", depth_encoding: str = "16UC1",
                           storage: str = "mcap", depth_stamp_offsets_ns: Sequence[int] | None = None,
                           base_frame: str = "base_link", tf_hold_ns: int = 200_000_000) -> Path:
    """A frame folder (``p2ag run --frames`` input) as a RealSense-style bag; ``names`` sets the order (default:
    sorted); the other options as :func:`write_frames_bag`."""
    from p2ag.io.frames import FrameFolder

    folder = FrameFolder.open(frames_dir)
    return write_frames_bag((folder.load(n) for n in (names or folder.names)), out, stamps_ns=stamps_ns, rgb_encoding=rgb_encoding,
                            depth_encoding=depth_encoding, storage=storage, depth_stamp_offsets_ns=depth_stamp_offsets_ns,
                            base_frame=base_frame, tf_hold_ns=tf_hold_ns)
