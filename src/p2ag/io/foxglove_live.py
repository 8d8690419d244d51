"""A live view of a run in the Foxglove app (``--foxglove [HOST:]PORT``), with ``foxglove-sdk``.

The SDK's WebSocket server (the Foxglove WebSocket protocol) listens on ``HOST:PORT``,
127.0.0.1 unless a host is given; open Foxglove, "Open connection", ``ws://127.0.0.1:PORT``.
Topics (schemas of the Foxglove SDK, protobuf encoded):

- ``/p2ag/overlay`` (``foxglove.CompressedImage``, JPEG): the overlay of each frame;
- ``/p2ag/detections`` (``foxglove.SceneUpdate``): one sphere (the fruit's width, coloured by
  ripeness) and a text label per fruit, in the base frame when the frame has ``T_base_cam``, else
  in the camera frame;
- ``/tf`` (``foxglove.FrameTransforms``): base -> camera, when the pose is known;
- ``/p2ag/map`` (``foxglove.SceneUpdate``) and ``/p2ag/grasp`` (``foxglove.PosesInFrame``):
  the fused map and the chosen grasp poses, from :meth:`FoxgloveLive.publish_map` (``p2ag demo``).

Nothing else leaves the process: the server only listens (no remote-access gateway, no cloud
upload, and the SDK has no telemetry); tests/io/test_foxglove_live.py checks the process's sockets.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Iterable, Mapping, Protocol, Sequence

import cv2
import numpy as np

from p2ag.errors import InputError
from p2ag.io.overlay import LABEL_COLOURS
from p2ag.jsontypes import JsonValue
from p2ag.types import Frame, Fruit, FruitObservation


class CycleCapture(Protocol):
    """One view of a perception cycle (``p2ag.harvest.observe.Capture``), as the live view reads it."""

    name: str
    frame: Frame
    observations: list[FruitObservation]


class FruitMap(Protocol):
    """A map of fused fruit (``p2ag.mapping.semantic_map.SemanticMap``)."""

    def fruits(self) -> list[Fruit]: ...


class CycleLook(Protocol):
    """A perception cycle (``p2ag.harvest.observe.Look``): its views and its map."""

    captures: Sequence[CycleCapture]
    semantic_map: FruitMap

DEFAULT_HOST = "127.0.0.1"
TOPICS = ("/p2ag/overlay", "/p2ag/detections", "/tf", "/p2ag/map", "/p2ag/grasp")
DEFAULT_FRUIT_SIZE_M = 0.06


def foxglove():
    try:
        import foxglove  # noqa: PLC0415 - optional extra
    except ImportError:
        raise InputError("needs foxglove-sdk: pip install 'p2ag[foxglove]'", option="foxglove") from None
    return foxglove


def parse_address(text: str) -> tuple[str, int]:
    """``PORT`` or ``HOST:PORT`` (``[::1]:PORT`` for IPv6) to (host, port); port 0 takes a free one."""
    text = str(text).strip()
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or DEFAULT_HOST
    try:
        p = int(port)
    except ValueError:
        raise InputError(f"takes [HOST:]PORT, got {text!r}", option="foxglove") from None
    if not 0 <= p <= 65535:
        raise InputError(f"port must be 0..65535, got {p}", option="foxglove")
    return host, p


def _stamp(ns: int):
    m = foxglove().messages
    return m.Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))


def _colour(label: str | None, alpha: float = 0.8):
    m = foxglove().messages
    r, g, b = (np.asarray(LABEL_COLOURS.get(label or "", (200, 200, 200)), dtype=float) / 255.0).tolist()
    return m.Color(r=r, g=g, b=b, a=alpha)


def _pose(xyz: Sequence[float], quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)):
    m = foxglove().messages
    return m.Pose(position=m.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                  orientation=m.Quaternion(x=float(quat_xyzw[0]), y=float(quat_xyzw[1]), z=float(quat_xyzw[2]), w=float(quat_xyzw[3])))


class FoxgloveLive:
    """A run sink (``add``/``close``/``abort``) that serves each frame to Foxglove as it is processed."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = 8765, base_frame: str = "base_link", name: str = "p2ag"):
        fg = foxglove()
        ch = fg.channels
        self.base_frame = base_frame
        self.context = fg.Context()
        try:
            self.server = fg.start_server(name=name, host=host, port=port, context=self.context)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types for bind faults
            raise InputError(f"{host}:{port}: cannot serve there ({' '.join(str(exc).split())[:200]})", option="foxglove") from None
        self.port = int(self.server.port)
        self.host = host
        sys.stderr.write(f"note: Foxglove live view at {self.url} (Foxglove: Open connection, Foxglove WebSocket)\n")
        self.overlay = ch.CompressedImageChannel("/p2ag/overlay", context=self.context)
        self.detections = ch.SceneUpdateChannel("/p2ag/detections", context=self.context)
        self.tf = ch.FrameTransformsChannel("/tf", context=self.context)
        self.map = ch.SceneUpdateChannel("/p2ag/map", context=self.context)
        self.grasp = ch.PosesInFrameChannel("/p2ag/grasp", context=self.context)
        self.count = 0

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # ------------------------------------------------------------------ a run's sink
    def add(self, frame: Frame, observations: list[FruitObservation], overlay_rgb: np.ndarray | None,
            extras: Mapping[str, JsonValue] | None = None) -> None:
        m = foxglove().messages
        extras = extras or {}
        stamp_ns = int(extras.get("stamp_ns", time.time_ns()))
        ts = _stamp(stamp_ns)
        cam_frame = str(extras.get("frame_id") or "camera")
        if overlay_rgb is not None:
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(overlay_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])
            if ok:
                self.overlay.log(m.CompressedImage(timestamp=ts, frame_id=cam_frame, data=buf.tobytes(), format="jpeg"),
                                 log_time=stamp_ns)
        in_base = frame.T_base_cam is not None
        if in_base:
            from p2ag.io.rosbag import matrix_to_quat_xyzw

            T = np.asarray(frame.T_base_cam)
            q = matrix_to_quat_xyzw(T[:3, :3])
            t = T[:3, 3]
            self.tf.log(m.FrameTransforms(transforms=[m.FrameTransform(
                timestamp=ts, parent_frame_id=self.base_frame, child_frame_id=cam_frame,
                translation=m.Vector3(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                rotation=m.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))]), log_time=stamp_ns)
        frame_id = self.base_frame if in_base else cam_frame
        up = (0.0, 0.0, 1.0) if in_base else (0.0, -1.0, 0.0)
        entities = [self._fruit_entity(ts, frame_id, f"fruit-{o.id}", xyz, o.width_m, o.label, o.label_probs, up)
                    for o in observations
                    if (xyz := (o.xyz_base_m if in_base else o.xyz_camera_m)) is not None]
        self.detections.log(m.SceneUpdate(deletions=[m.SceneEntityDeletion(timestamp=ts, type=m.SceneEntityDeletionType.All, id="")],
                                          entities=entities), log_time=stamp_ns)
        self.count += 1

    def _fruit_entity(self, ts, frame_id: str, eid: str, xyz, size_m: float | None, label: str | None,
                      probs: dict | None, up: Sequence[float]):
        m = foxglove().messages
        size = float(size_m) if size_m else DEFAULT_FRUIT_SIZE_M
        caption = label or "tomato"
        if label and probs:
            caption += f" {probs.get(label, 0.0):.2f}"
        text_at = np.asarray(xyz, dtype=float) + np.asarray(up) * (size / 2 + 0.02)
        return m.SceneEntity(
            timestamp=ts, frame_id=frame_id, id=eid, frame_locked=False,
            spheres=[m.SpherePrimitive(pose=_pose(xyz), size=m.Vector3(x=size, y=size, z=size), color=_colour(label))],
            texts=[m.TextPrimitive(pose=_pose(text_at), billboard=True, font_size=14.0, scale_invariant=True,
                                   color=m.Color(r=1.0, g=1.0, b=1.0, a=1.0), text=caption)])

    # ------------------------------------------------------------------ the map and the plan (demo, plan)
    def publish_map(self, fruits: Iterable[object], grasp_poses: Sequence[np.ndarray] = (), stamp_ns: int | None = None) -> None:
        """The fused map (anything with ``id``, ``center_base_m``/``xyz_base_m``, ``radius_m``/``width_m``,
        ``label``) and, for a plan, its grasp poses (4x4, base frame)."""
        from p2ag.io.rosbag import matrix_to_quat_xyzw

        m = foxglove().messages
        stamp_ns = time.time_ns() if stamp_ns is None else int(stamp_ns)
        ts = _stamp(stamp_ns)
        entities = []
        for f in fruits:
            xyz = getattr(f, "center_base_m", None)
            xyz = getattr(f, "xyz_base_m", None) if xyz is None else xyz
            if xyz is None:
                continue
            r = getattr(f, "radius_m", None)
            size = 2 * float(r) if r else getattr(f, "width_m", None)
            entities.append(self._fruit_entity(ts, self.base_frame, f"map-{getattr(f, 'id', len(entities))}", xyz, size,
                                               getattr(f, "label", None), getattr(f, "label_probs", None), (0.0, 0.0, 1.0)))
        self.map.log(m.SceneUpdate(deletions=[m.SceneEntityDeletion(timestamp=ts, type=m.SceneEntityDeletionType.All, id="")],
                                   entities=entities), log_time=stamp_ns)
        poses = []
        for T in grasp_poses:
            T = np.asarray(T, dtype=float)
            poses.append(_pose(T[:3, 3], matrix_to_quat_xyzw(T[:3, :3])))
        if poses or grasp_poses is not None:
            self.grasp.log(m.PosesInFrame(timestamp=ts, frame_id=self.base_frame, poses=poses), log_time=stamp_ns)

    def log_cycle(self, look: CycleLook, plan: object | None) -> None:
        """One perception cycle of ``p2ag demo`` / ``plan``: each view (overlay, detections, camera pose),
        then the map and the plan's pre-grasp and grasp poses."""
        from p2ag.io.overlay import draw_overlay

        for cap in look.captures:
            overlay = draw_overlay(cap.frame.rgb, cap.observations, None)
            self.add(cap.frame, cap.observations, overlay, {"frame_id": f"camera_{cap.name}"})
        poses = [T for T in (getattr(plan, "T_base_pregrasp", None), getattr(plan, "T_base_grasp", None)) if T is not None]
        self.publish_map(look.semantic_map.fruits(), poses)

    def close(self) -> None:
        self.server.stop()

    def abort(self) -> None:
        try:
            self.server.stop()
        except Exception:  # noqa: BLE001 - closing after a failure
            pass
