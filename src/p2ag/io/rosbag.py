"""ROS bags as a frame source: what ``p2ag run --bag`` reads (pure-Python ``rosbags``, no ROS install).

A ROS 2 bag (sqlite3 or MCAP storage, a folder with ``metadata.yaml``) or a ROS 1 ``.bag`` file:

- colour: ``sensor_msgs/msg/Image`` (rgb8, bgr8, rgba8, bgra8) or ``sensor_msgs/msg/CompressedImage``;
- depth: ``sensor_msgs/msg/Image`` 16UC1/mono16 (millimetres) or 32FC1 (metres), aligned to colour
  (the RealSense ``aligned_depth_to_color`` convention);
- intrinsics: the ``sensor_msgs/msg/CameraInfo`` beside the colour topic (``K``; images are taken
  as undistorted);
- poses: ``/tf`` and ``/tf_static`` (``tf2_msgs/msg/TFMessage``), the chain from the base frame to
  the image's ``frame_id`` at the colour stamp, interpolated between the two nearest transforms.

:class:`BagFrames` has the interface of :class:`p2ag.io.frames.FrameFolder` (``names``, ``camera``,
``poses``, ``has_depth``, ``load``, ``check_all``, ``notes``, ``extras``), so
:func:`p2ag.pipeline.run_frames` runs either. Frames are named by their order (``000000``, ...).
Every fault is an :class:`~p2ag.errors.InputError` naming the bag and the topic.
"""

from __future__ import annotations

import bisect
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.geometry.distortion import Lens
from p2ag.geometry.transforms import matrix_to_quat_xyzw, quat_slerp, quat_xyzw_to_matrix  # noqa: F401 (matrix_to_quat_xyzw: re-exported)
from p2ag.io.registration import MAX_BASELINE_M, ColourDepthGeometry
from p2ag.io.ros_msgs import CameraInfoMsg, CompressedImageMsg, ImageMsg, TFMessageMsg
from p2ag.jsontypes import JsonObject
from p2ag.types import MAX_TRANSLATION_M, CameraIntrinsics, Frame

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
COLOUR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}  # channels, BGR order
DEPTH_ENCODINGS = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", 1.0)}  # dtype, metres per unit
DEFAULT_MAX_DT_S = 0.02
TF_EXTRAPOLATION_S = 0.1  # a dynamic transform is held this long past its first/last sample


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _frame_id(text: str) -> str:
    return str(text).lstrip("/")


def _where(bag: Path, topic: str) -> str:
    return f"{bag} [{topic}]"


# ----------------------------------------------------------------------------- decoding
def decode_colour(msg: ImageMsg | CompressedImageMsg, msgtype: str, where: str) -> np.ndarray:
    """RGB uint8 (H, W, 3) from an Image (rgb8/bgr8/rgba8/bgra8) or a CompressedImage."""
    if msgtype == COMPRESSED:
        data = np.asarray(msg.data, dtype=np.uint8)
        img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if img is None:
            raise InputError(f"compressed image ({msg.format or 'no format'}) cannot be decoded", where)
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = str(msg.encoding)
    if enc not in COLOUR_ENCODINGS:
        raise InputError(f"unknown colour image encoding {enc!r} (expected one of {', '.join(COLOUR_ENCODINGS)})", where)
    channels, bgr = COLOUR_ENCODINGS[enc]
    arr = _rows(msg, channels, np.dtype(np.uint8), where)
    arr = arr.reshape(msg.height, msg.width, channels)[..., :3]
    return np.ascontiguousarray(arr[..., ::-1] if bgr else arr)


def decode_depth(msg: ImageMsg, where: str) -> np.ndarray:
    """float32 metres (H, W) from a 16UC1/mono16 (mm) or 32FC1 (m) Image; 0/NaN = no reading."""
    enc = str(msg.encoding)
    if enc not in DEPTH_ENCODINGS:
        raise InputError(f"unknown depth image encoding {enc!r} (expected one of {', '.join(DEPTH_ENCODINGS)})", where)
    kind, scale = DEPTH_ENCODINGS[enc]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    arr = _rows(msg, 1, dtype, where).reshape(msg.height, msg.width)
    out = arr.astype(np.float32)
    if scale != 1.0:
        out *= np.float32(scale)
    return out


def _rows(msg: Any, channels: int, dtype: np.dtype, where: str) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < row or data.size < h * step:
        raise InputError(f"image data does not fit its size ({w}x{h}, step {step}, {data.size} bytes)", where)
    rows = data[: h * step].reshape(h, step)[:, :row]
    return np.ascontiguousarray(rows).view(dtype)


def camera_from_info(msg: CameraInfoMsg, where: str) -> CameraIntrinsics:
    """Intrinsics from a CameraInfo's K (ROS 2 ``k``, ROS 1 ``K``), checked."""
    K = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else getattr(msg, "K"), dtype=np.float64).reshape(-1)
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0 or msg.width <= 0 or msg.height <= 0:
        raise InputError(f"CameraInfo has zero or invalid intrinsics (K {K.tolist()}, {msg.width}x{msg.height})", where)
    return CameraIntrinsics(fx=float(K[0]), fy=float(K[4]), cx=float(K[2]), cy=float(K[5]), width=int(msg.width), height=int(msg.height))


# ----------------------------------------------------------------------------- transforms
def _T(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_xyzw_to_matrix(q)
    T[:3, 3] = t
    return T


@dataclass
class _Edge:
    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)
    translations: list[np.ndarray] = field(default_factory=list)
    quaternions: list[np.ndarray] = field(default_factory=list)  # x, y, z, w


class TfBuffer:
    """Transforms of ``/tf`` and ``/tf_static``: a tree of frames, looked up at any stamp.

    A dynamic edge is interpolated between its two samples around the stamp (translation linearly,
    rotation by slerp) and held for :data:`TF_EXTRAPOLATION_S` past its ends; a static edge holds always.
    """

    def __init__(self, extrapolation_s: float = TF_EXTRAPOLATION_S):
        self.edges: dict[str, _Edge] = {}
        self.extrapolation_ns = int(extrapolation_s * 1e9)
        self.skipped: dict[str, int] = {}  # why a transform was left out -> how many (see :meth:`notes`)

    def _skip(self, why: str) -> None:
        self.skipped[why] = self.skipped.get(why, 0) + 1

    def add(self, parent: str, child: str, stamp_ns: int, translation: Iterable[float], quat_xyzw: Iterable[float], static: bool = False) -> None:
        """Add one sample of the edge parent -> child. A sample that is no rigid transform (NaN or
        infinite numbers, a zero quaternion, a translation beyond MAX_TRANSLATION_M) or whose child is
        its own parent is left out and counted in :attr:`skipped`; the edge keeps its good samples."""
        parent, child = _frame_id(parent), _frame_id(child)
        t, q = np.asarray(list(translation), dtype=np.float64), np.asarray(list(quat_xyzw), dtype=np.float64)
        if parent == child:
            self._skip(f"transform from a frame to itself ('{child}')")
            return
        with np.errstate(all="ignore"):
            q_norm = float(np.linalg.norm(q / np.max(np.abs(q)))) if np.all(np.isfinite(q)) and np.any(q) else 0.0
        if not (t.shape == (3,) and q.shape == (4,) and np.all(np.isfinite(t)) and q_norm > 1e-9):
            self._skip("transform with NaN/infinite numbers or a zero quaternion")
            return
        if np.any(np.abs(t) > MAX_TRANSLATION_M):
            self._skip(f"transform with a translation beyond {MAX_TRANSLATION_M:g} m")
            return
        q = q / np.max(np.abs(q))  # no overflow in the norms taken later
        edge = self.edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            edge = self.edges[child] = _Edge(parent, static)
        if static:
            edge.stamps, edge.translations, edge.quaternions = [stamp_ns], [t], [q]
            return
        i = bisect.bisect_right(edge.stamps, stamp_ns)
        edge.stamps.insert(i, stamp_ns)
        edge.translations.insert(i, t)
        edge.quaternions.insert(i, q)

    def notes(self) -> list[str]:
        """One line per kind of transform that was left out."""
        return [f"{n} /tf or /tf_static {why} skipped" for why, n in sorted(self.skipped.items())]

    def add_message(self, msg: TFMessageMsg, static: bool) -> None:
        for tr in msg.transforms:
            tt, rr = tr.transform.translation, tr.transform.rotation
            self.add(tr.header.frame_id, tr.child_frame_id, _ns(tr.header.stamp), (tt.x, tt.y, tt.z), (rr.x, rr.y, rr.z, rr.w), static)

    def _edge_at(self, edge: _Edge, stamp_ns: int) -> np.ndarray | None:
        if not edge.stamps:
            return None
        if edge.static or len(edge.stamps) == 1:
            if not edge.static and abs(stamp_ns - edge.stamps[0]) > self.extrapolation_ns:
                return None
            return _T(edge.translations[0], edge.quaternions[0])
        s = edge.stamps
        if stamp_ns <= s[0]:
            return _T(edge.translations[0], edge.quaternions[0]) if s[0] - stamp_ns <= self.extrapolation_ns else None
        if stamp_ns >= s[-1]:
            return _T(edge.translations[-1], edge.quaternions[-1]) if stamp_ns - s[-1] <= self.extrapolation_ns else None
        i = bisect.bisect_right(s, stamp_ns)
        a = (stamp_ns - s[i - 1]) / (s[i] - s[i - 1])
        t = (1 - a) * edge.translations[i - 1] + a * edge.translations[i]
        return _T(t, quat_slerp(edge.quaternions[i - 1], edge.quaternions[i], a))

    def _to_root(self, frame: str, stamp_ns: int) -> dict[str, np.ndarray]:
        """T_ancestor_frame for the frame and each of its ancestors (up to an edge with no sample then).

        A chain that comes back to a frame already on it (a cycle of any length) is an InputError."""
        chain = {frame: np.eye(4)}
        path = [frame]
        T, cur = np.eye(4), frame
        while cur in self.edges:
            edge = self.edges[cur]
            T_parent_cur = self._edge_at(edge, stamp_ns)
            if T_parent_cur is None:
                return chain
            if edge.parent in chain:
                loop = path[path.index(edge.parent):] + [edge.parent]
                raise InputError(f"the TF tree has a cycle ({' -> '.join(reversed(loop))}): a frame may have one parent "
                                 "and no frame may be its own ancestor")
            T = T_parent_cur @ T
            cur = edge.parent
            chain[cur] = T
            path.append(cur)
        return chain

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray | None:
        """T_target_source at the stamp, or None when the tree has no chain between them then."""
        target, source = _frame_id(target), _frame_id(source)
        up_s = self._to_root(source, stamp_ns)
        up_t = self._to_root(target, stamp_ns)
        for anc, T_anc_source in up_s.items():
            if anc in up_t:
                T_anc_target = up_t[anc]
                R, t = T_anc_target[:3, :3], T_anc_target[:3, 3]
                inv = np.eye(4)
                inv[:3, :3], inv[:3, 3] = R.T, -R.T @ t
                return inv @ T_anc_source
        return None

    @property
    def frames(self) -> list[str]:
        return sorted(set(self.edges) | {e.parent for e in self.edges.values()})


# ----------------------------------------------------------------------------- the bag
@dataclass
class _Msg:
    """Where one colour or depth message sits in the bag, and its header."""

    log_ns: int
    nth: int  # index among this topic's messages with the same log time
    stamp_ns: int
    frame_id: str


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader

    from p2ag.io.ros_msgs import typestore

    if not path.exists():
        raise InputError("bag not found", path)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError("not a ROS 2 bag: the folder has no metadata.yaml", path)
    if path.is_file() and path.suffix != ".bag":
        raise InputError("not a bag: give a ROS 2 bag folder (metadata.yaml + .db3/.mcap) or a ROS 1 .bag file", path)
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # noqa: BLE001 - any reader fault is a bad bag for the user
        raise InputError(f"cannot be read as a bag ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})", path) from None
    return reader


def _messages(reader, where: str | Path, **query):
    """``reader.messages(**query)``; a storage fault met while reading (a truncated or damaged
    database, a chunk that does not decompress) is an InputError naming the bag."""
    it = reader.messages(**query)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - any storage fault is a bad bag for the user
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise InputError(f"cannot be read as a bag: damaged while reading its messages ({type(exc).__name__}: {first[:120]})",
                             where) from None
        yield item


def _first(reader, conns, where: str):
    for conn, _, raw in _messages(reader, where, connections=conns):
        return _deser(reader, raw, conn.msgtype, where)
    return None


def _deser(reader, raw: bytes, msgtype: str, where: str):
    try:
        return reader.deserialize(raw, msgtype)
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"message cannot be decoded as {msgtype} ({type(exc).__name__})", where) from None


def _listing(topics: dict) -> str:
    return ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items())) or "no topics"


@dataclass
class BagFrames:
    """A bag read as frames; same interface as :class:`p2ag.io.frames.FrameFolder`.

    Open with :meth:`open`, which reads the whole bag once and checks every message, so that a bad
    message fails before any output is written (:meth:`check_all` is then free).
    """

    path: Path
    camera: CameraIntrinsics
    names: list[str]
    rgb_topic: str
    rgb_type: str
    depth_topic: str | None
    camera_info_topic: str
    base_frame: str
    colour: list[_Msg]
    depth_for: list[_Msg | None]
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    has_depth: bool = False
    _notes: list[str] = field(default_factory=list)
    geometry: ColourDepthGeometry | None = None  # undistortion and depth registration (io/registration.py)
    T_colour_depth: list[np.ndarray | None] = field(default_factory=list)  # per colour frame, when depth is registered
    _reader: Any = field(default=None, repr=False)
    _finalizer: Any = field(default=None, repr=False)

    # ------------------------------------------------------------------ opening
    @classmethod
    def open(cls, path: str | Path, rgb_topic: str | None = None, depth_topic: str | None = None,
             camera_info_topic: str | None = None, base_frame: str = "base_link",
             max_dt_s: float = DEFAULT_MAX_DT_S, depth_camera_info_topic: str | None = None) -> "BagFrames":
        path = Path(path)
        if not (max_dt_s >= 0):
            raise InputError(f"must be zero or more seconds, got {max_dt_s}", option="max_dt_s")
        reader = _open_reader(path)
        try:
            return cls._index(reader, path, rgb_topic, depth_topic, camera_info_topic, base_frame, max_dt_s, depth_camera_info_topic)
        finally:
            reader.close()

    @classmethod
    def _index(cls, reader, path: Path, rgb_topic, depth_topic, camera_info_topic, base_frame: str, max_dt_s: float,
               depth_camera_info_topic: str | None = None) -> "BagFrames":
        topics = reader.topics
        rgb_topic, rgb_type = _pick_colour(reader, path, topics, rgb_topic)
        depth_topic = _pick_depth(reader, path, topics, depth_topic)
        info_topic = _pick_camera_info(path, topics, rgb_topic, camera_info_topic)

        info_where = _where(path, info_topic)
        info = _first(reader, topics[info_topic].connections, info_where)
        if info is None:
            raise InputError("CameraInfo topic has no messages", info_where)
        camera = camera_from_info(info, info_where)
        notes: list[str] = []
        geometry = _geometry(reader, path, topics, info, info_topic, camera, rgb_topic, depth_topic, depth_camera_info_topic)
        notes += geometry.notes(str(path))

        tf = TfBuffer()
        tf_conns = {c.id: t == "/tf_static" for t, i in topics.items() if i.msgtype == TF_MESSAGE for c in i.connections}
        rgb_where = _where(path, rgb_topic)
        depth_where = _where(path, depth_topic) if depth_topic else ""
        colour: list[_Msg] = []
        depth: list[_Msg] = []
        seen: dict[tuple[str, int], int] = {}
        conns = list(topics[rgb_topic].connections) + [c for t, i in topics.items() if i.msgtype == TF_MESSAGE for c in i.connections]
        if depth_topic:
            conns += list(topics[depth_topic].connections)
        for conn, log_ns, raw in _messages(reader, path, connections=conns):
            if conn.id in tf_conns:
                tf.add_message(_deser(reader, raw, conn.msgtype, _where(path, conn.topic)), static=tf_conns[conn.id])
                continue
            key = (conn.topic, log_ns)
            nth = seen.get(key, 0)
            seen[key] = nth + 1
            if conn.topic == rgb_topic:
                msg = _deser(reader, raw, conn.msgtype, rgb_where)
                rgb = decode_colour(msg, conn.msgtype, rgb_where)
                if (rgb.shape[1], rgb.shape[0]) != camera.size:
                    raise InputError(f"image is {rgb.shape[1]}x{rgb.shape[0]} but CameraInfo on {info_topic} says "
                                     f"{camera.width}x{camera.height}", rgb_where)
                colour.append(_Msg(log_ns, nth, _ns(msg.header.stamp), _frame_id(msg.header.frame_id)))
            else:
                msg = _deser(reader, raw, conn.msgtype, depth_where)
                d = decode_depth(msg, depth_where)
                if (d.shape[1], d.shape[0]) != geometry.depth_size:
                    want = geometry.depth_size
                    raise InputError(f"depth is {d.shape[1]}x{d.shape[0]} but " + (
                        f"its CameraInfo says {want[0]}x{want[1]}" if geometry.registers else
                        f"the colour image is {want[0]}x{want[1]} (and the depth's frame_id is the colour's)"), depth_where)
                depth.append(_Msg(log_ns, nth, _ns(msg.header.stamp), _frame_id(msg.header.frame_id)))
        if not colour:
            raise InputError("colour topic has no messages", rgb_where)
        colour.sort(key=lambda m: (m.stamp_ns, m.log_ns, m.nth))
        names = [f"{i:06d}" for i in range(len(colour))]

        depth_for = pair_by_stamp([m.stamp_ns for m in colour], [m.stamp_ns for m in depth], max_dt_s)
        depth_msgs = [None if j is None else depth[j] for j in depth_for]
        if not depth_topic:
            notes.append(f"{path} has no depth topic: 3D fields (depth_m, xyz_*, width_m) will be null")
        else:
            unpaired = sum(j is None for j in depth_for)
            if unpaired:
                notes.append(f"{unpaired} of {len(colour)} colour frame(s) have no depth on {depth_topic} within "
                             f"{max_dt_s * 1000:g} ms (the pairing tolerance): their 3D fields are null")

        poses: dict[str, np.ndarray] = {}
        for name, m in zip(names, colour):
            try:
                T = tf.lookup(base_frame, m.frame_id, m.stamp_ns)
            except InputError as exc:
                raise InputError(exc.fault, _where(path, "/tf")) from None
            if T is not None:
                poses[name] = T
        notes += [f"{path}: {n}" for n in tf.notes()]
        T_colour_depth: list[np.ndarray | None] = []
        if geometry.registers:
            for m, dm in zip(colour, depth_msgs):
                T_colour_depth.append(None if dm is None else _depth_to_colour(tf, path, m, dm))
        if not poses:
            have = ", ".join(tf.frames) or "none"
            notes.append(f"{path}: no TF chain from '{base_frame}' to '{colour[0].frame_id}' (frames in /tf, /tf_static: {have}; "
                         "check the base frame asked for): xyz_base_m will be null")
        elif len(poses) < len(names):
            notes.append(f"{len(names) - len(poses)} of {len(names)} frame(s) have no TF chain from '{base_frame}' at their stamp: "
                         "their xyz_base_m is null")
        return cls(path, camera, names, rgb_topic, topics[rgb_topic].msgtype, depth_topic, info_topic, base_frame,
                   colour, depth_msgs, poses, bool(depth_topic), notes, geometry, T_colour_depth)

    # ------------------------------------------------------------------ the FrameFolder interface
    def notes(self) -> list[str]:
        """What the run should say once (no depth, no TF chain, ...)."""
        return list(self._notes)

    def extras(self, name: str) -> JsonObject:
        """Fields added to the frame's JSON record."""
        m = self.colour[self.names.index(name)]
        return {"stamp_ns": m.stamp_ns, "frame_id": m.frame_id}

    def stamp_ns(self, name: str) -> int:
        return self.colour[self.names.index(name)].stamp_ns

    def frame_id(self, name: str) -> str:
        return self.colour[self.names.index(name)].frame_id

    def check_all(self) -> None:
        """Every message was decoded and checked by :meth:`open`."""

    def load(self, name: str) -> Frame:
        """Read one frame (the bag stays open between calls; :meth:`close` or garbage collection closes it)."""
        i = self.names.index(name)
        if self._reader is None:
            self._reader = _open_reader(self.path)
            self._finalizer = weakref.finalize(self, self._reader.close)
        return self._load(self._reader, i)

    def close(self) -> None:
        if self._finalizer is not None:
            self._finalizer()
        self._reader = self._finalizer = None

    def frames(self) -> list[Frame]:
        """All frames, in order (one pass over the bag per frame's messages)."""
        reader = _open_reader(self.path)
        try:
            return [self._load(reader, i) for i in range(len(self.names))]
        finally:
            reader.close()

    def _read(self, reader, topic: str, m: _Msg):
        conns = reader.topics[topic].connections
        for k, (conn, _, raw) in enumerate(_messages(reader, self.path, connections=conns, start=m.log_ns, stop=m.log_ns + 1)):
            if k == m.nth:
                return conn, _deser(reader, raw, conn.msgtype, _where(self.path, topic))
        raise InputError("message disappeared while reading (bag changed?)", _where(self.path, topic))

    def _load(self, reader, i: int) -> Frame:
        name = self.names[i]
        conn, msg = self._read(reader, self.rgb_topic, self.colour[i])
        rgb = decode_colour(msg, conn.msgtype, _where(self.path, self.rgb_topic))
        depth = None
        dm = self.depth_for[i]
        if self.depth_topic and dm is not None:  # a colour frame without a depth partner runs without depth
            _, dmsg = self._read(reader, self.depth_topic, dm)
            depth = decode_depth(dmsg, _where(self.path, self.depth_topic))
            if self.geometry is not None:
                depth = self.geometry.depth(depth, self.T_colour_depth[i] if self.geometry.registers else None)
        if self.geometry is not None:
            rgb = self.geometry.rgb(rgb)
        return Frame(rgb=rgb, camera=self.camera, depth_m=depth, T_base_cam=self.poses.get(name), name=name)


def lens_from_info(msg: CameraInfoMsg, where: str) -> Lens | None:
    """The distortion of a CameraInfo (``distortion_model`` and ``D``; ROS 1 ``D``), None when it has none."""
    model = getattr(msg, "distortion_model", "") or ""
    d = getattr(msg, "d", None) if hasattr(msg, "d") else getattr(msg, "D", [])
    return Lens.from_model(model, [] if d is None else d, where)


def _geometry(reader, path: Path, topics: dict, info: Any, info_topic: str, camera: CameraIntrinsics, rgb_topic: str,
              depth_topic: str | None, depth_info_topic: str | None) -> ColourDepthGeometry:
    """The colour lens, and whether depth is in its own frame (another frame_id or size than colour):
    then its CameraInfo (``depth_info_topic`` or the one beside the depth topic) too."""
    colour_lens = lens_from_info(info, _where(path, info_topic))
    if depth_info_topic is not None:
        _check_named(path, topics, depth_info_topic, (CAMERA_INFO,), "depth_camera_info_topic")
    if not depth_topic:
        return ColourDepthGeometry(camera, colour_lens)
    first_rgb = _first(reader, topics[rgb_topic].connections, _where(path, rgb_topic))
    first_depth = _first(reader, topics[depth_topic].connections, _where(path, depth_topic))
    if first_rgb is None or first_depth is None:
        return ColourDepthGeometry(camera, colour_lens)
    colour_frame, depth_frame = _frame_id(first_rgb.header.frame_id), _frame_id(first_depth.header.frame_id)
    same_size = (int(first_depth.width), int(first_depth.height)) == camera.size
    if depth_info_topic is None and colour_frame == depth_frame and same_size:
        return ColourDepthGeometry(camera, colour_lens)  # aligned to colour
    if depth_info_topic is None:
        beside = f"{depth_topic.rsplit('/', 1)[0]}/camera_info"
        if beside not in topics or topics[beside].msgtype != CAMERA_INFO:
            why = (f"its frame '{depth_frame}' is not the colour's '{colour_frame}'" if colour_frame != depth_frame else
                   f"it is {first_depth.width}x{first_depth.height}, the colour image {camera.width}x{camera.height}")
            raise InputError(f"depth is not aligned to colour ({why}) and there is no {beside} to register it with; "
                             "set `depth_camera_info_topic`", _where(path, depth_topic), mentions=("depth_camera_info_topic",))
        depth_info_topic = beside
    where = _where(path, depth_info_topic)
    dinfo = _first(reader, topics[depth_info_topic].connections, where)
    if dinfo is None:
        raise InputError("CameraInfo topic has no messages", where)
    return ColourDepthGeometry(camera, colour_lens, camera_from_info(dinfo, where), lens_from_info(dinfo, where))


def _depth_to_colour(tf: TfBuffer, path: Path, colour: _Msg, depth: _Msg) -> np.ndarray:
    """T_colour_depth at the depth image's stamp, or one InputError when /tf has no such chain."""
    try:
        T = tf.lookup(colour.frame_id, depth.frame_id, depth.stamp_ns)
    except InputError as exc:
        raise InputError(exc.fault, _where(path, "/tf")) from None
    if T is None:
        have = ", ".join(tf.frames) or "none"
        raise InputError(f"depth is in frame '{depth.frame_id}' and colour in '{colour.frame_id}', but /tf and /tf_static have "
                         f"no transform between them at {depth.stamp_ns} ns (frames: {have}); it is needed to register the depth "
                         "into the colour camera", path)
    if np.linalg.norm(T[:3, 3]) > MAX_BASELINE_M:
        raise InputError(f"the transform from depth frame '{depth.frame_id}' to colour frame '{colour.frame_id}' is "
                         f"{np.linalg.norm(T[:3, 3]):.3g} m long: not one camera's sensors", _where(path, "/tf"))
    return T


def pair_by_stamp(colour_ns: list[int], depth_ns: list[int], max_dt_s: float) -> list[int | None]:
    """For each colour stamp, the index of the nearest depth stamp within ``max_dt_s``, else None."""
    order = sorted(range(len(depth_ns)), key=lambda j: depth_ns[j])
    sorted_ns = [depth_ns[j] for j in order]
    tol = int(round(max_dt_s * 1e9))
    out: list[int | None] = []
    for c in colour_ns:
        k = bisect.bisect_left(sorted_ns, c)
        best = None
        for kk in (k - 1, k):
            if 0 <= kk < len(sorted_ns) and abs(sorted_ns[kk] - c) <= tol:
                if best is None or abs(sorted_ns[kk] - c) < abs(sorted_ns[best] - c):
                    best = kk
        out.append(None if best is None else order[best])
    return out


# ----------------------------------------------------------------------------- topic selection
def _check_named(path: Path, topics: dict, topic: str, types: tuple[str, ...], option: str) -> None:
    if topic not in topics:
        raise InputError(f"{topic}: no such topic in the bag (it has: {_listing(topics)})", path, option=option)
    if topics[topic].msgtype not in types:
        raise InputError(f"topic is {topics[topic].msgtype}, expected {' or '.join(types)}", _where(path, topic), option=option)


def _image_encoding(reader, path: Path, topic: str, info) -> str | None:
    msg = _first(reader, info.connections, _where(path, topic))
    return None if msg is None else str(msg.encoding)


def _pick_colour(reader, path: Path, topics: dict, chosen: str | None) -> tuple[str, str]:
    if chosen:
        _check_named(path, topics, chosen, (IMAGE, COMPRESSED), "rgb_topic")
        return chosen, topics[chosen].msgtype
    cands, unknown = [], []
    for t, info in sorted(topics.items()):
        if info.msgtype == COMPRESSED and "compresseddepth" not in t.lower() and "depth" not in t.lower():
            cands.append(t)
        elif info.msgtype == IMAGE:
            enc = _image_encoding(reader, path, t, info)
            if enc in COLOUR_ENCODINGS:
                cands.append(t)
            elif enc is not None and enc not in DEPTH_ENCODINGS:
                unknown.append((t, enc))
    if not cands and len(unknown) == 1:
        t, enc = unknown[0]
        raise InputError(f"unknown image encoding {enc!r} (colour must be Image {', '.join(COLOUR_ENCODINGS)} or a CompressedImage)",
                         _where(path, t))
    if len(cands) != 1:
        what = "no colour image topic" if not cands else f"{len(cands)} colour image topics ({', '.join(cands)})"
        raise InputError(f"{what} (Image rgb8/bgr8/rgba8/bgra8 or CompressedImage); set `rgb_topic`. "
                         f"The bag has: {_listing(topics)}", path, mentions=("rgb_topic",))
    return cands[0], topics[cands[0]].msgtype


def _pick_depth(reader, path: Path, topics: dict, chosen: str | None) -> str | None:
    if chosen:
        _check_named(path, topics, chosen, (IMAGE,), "depth_topic")
        return chosen
    cands = [t for t, info in sorted(topics.items())
             if info.msgtype == IMAGE and _image_encoding(reader, path, t, info) in DEPTH_ENCODINGS]
    if len(cands) > 1:
        aligned = [t for t in cands if "aligned_depth_to_color" in t]
        if len(aligned) == 1:
            return aligned[0]
        raise InputError(f"{len(cands)} depth image topics ({', '.join(cands)}); set `depth_topic`", path, mentions=("depth_topic",))
    return cands[0] if cands else None


def _pick_camera_info(path: Path, topics: dict, rgb_topic: str, chosen: str | None) -> str:
    if chosen:
        _check_named(path, topics, chosen, (CAMERA_INFO,), "camera_info_topic")
        return chosen
    infos = sorted(t for t, i in topics.items() if i.msgtype == CAMERA_INFO)
    base = rgb_topic[: -len("/compressed")] if rgb_topic.endswith("/compressed") else rgb_topic
    parent = base.rsplit("/", 1)[0]
    beside = f"{parent}/camera_info"
    if beside in infos:
        return beside
    if len(infos) == 1:
        return infos[0]
    what = "no CameraInfo topic" if not infos else f"no {beside} and {len(infos)} CameraInfo topics ({', '.join(infos)})"
    raise InputError(f"{what} for colour topic {rgb_topic}; set `camera_info_topic`", path, mentions=("camera_info_topic",))


# ----------------------------------------------------------------------------- plain functions
def count_bag_frames(path: str | Path) -> int:
    """The number of colour frames of a bag from its index alone (no message is decoded): the
    messages of its one colour topic (0 when it has none or several)."""
    reader = _open_reader(Path(path))
    try:
        colour = [c for c in reader.connections if c.msgtype in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
                  and "depth" not in c.topic]
        topics = {c.topic for c in colour}
        return sum(c.msgcount for c in colour) if len(topics) == 1 else 0
    finally:
        reader.close()


def read_bag_frames(path: str | Path, rgb_topic: str | None = None, depth_topic: str | None = None,
                    camera_info_topic: str | None = None, base_frame: str = "base_link",
                    max_dt_s: float = DEFAULT_MAX_DT_S) -> list[Frame]:
    """Every colour frame of a bag as a :class:`~p2ag.types.Frame` (named 000000, ...), checked first."""
    return BagFrames.open(path, rgb_topic, depth_topic, camera_info_topic, base_frame, max_dt_s).frames()
