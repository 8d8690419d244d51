"""3D recordings of what p2ag saw and decided, as rerun ``.rrd`` files (``rerun-sdk``).

Entity layout (base frame z up at ``world``):

- ``world/<view>``: the camera pose (``Transform3D`` of ``T_base_cam``), under it ``image``
  (``Pinhole`` + the colour ``Image`` + ``DepthImage``, 2D fruit boxes in ``image/fruits``),
  ``points`` (the depth back-projected, coloured by the image) and ``fruits`` (each fruit's 3D point,
  coloured by ripeness, labelled);
- ``world/map/fruits``: the semantic map's fruits as ellipsoids coloured by ripeness, labelled;
- ``world/plan``: the pre-grasp and grasp poses as axes (``pregrasp``, ``grasp``) and the approach.

Recordings are only ever saved to a file (:class:`RerunRecording`); no viewer is spawned and nothing
is sent anywhere. The rerun SDK collects no usage data when it writes files; its viewer and CLI do
unless ``rerun analytics disable`` was run once. Open a recording with ``rerun FILE.rrd``.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import AtomicOutput
from p2ag.geometry.camera import depth_to_points
from p2ag.io.overlay import LABEL_COLOURS
from p2ag.jsontypes import JsonValue
from p2ag.types import Frame, Fruit, FruitObservation, HarvestPlan

if TYPE_CHECKING:
    import rerun as rr

UNLABELLED_RGB = (200, 200, 200)
APP_ID = "p2ag"


def _rr():
    import rerun as rr

    return rr


def _colour(label: str | None) -> tuple[int, int, int]:
    return LABEL_COLOURS.get(label or "", UNLABELLED_RGB)


def _caption(label: str | None, probs: dict[str, float] | None, prefix: str = "") -> str:
    text = f"{prefix}{label or 'tomato'}"
    if label and probs and label in probs:
        text += f" {probs[label]:.2f}"
    return text


def check_rrd_path(path: Path, option: str = "rerun_path") -> None:
    """Fail before any work when the recording cannot be written there."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError("the recording file must end in .rrd", path, option=option)
    if path.is_dir():
        raise InputError("is a folder", path, option=option)
    if not path.absolute().parent.is_dir():
        raise InputError("parent folder does not exist", path.absolute().parent, option=option)


class RerunRecording(AtomicOutput):
    """A recording stream that writes to ``path`` only (via a temporary file renamed on :meth:`close`).

    ``rec`` is the ``rerun.RecordingStream``; the ``log_*`` functions of this module take it. As a
    sink of :func:`p2ag.pipeline.run_frames`, :meth:`add` logs each frame on the ``frame`` timeline.
    """

    def __init__(self, path: str | Path, application_id: str = APP_ID):
        rr = _rr()
        self.path = Path(path)
        check_rrd_path(self.path)
        self._tmp = self.path.absolute().parent / f".{self.path.stem}.tmp-{uuid.uuid4().hex[:8]}.rrd"
        self.rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        self.rec.save(self._tmp)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.count = 0

    def add(self, frame: Frame, observations: list[FruitObservation], overlay_rgb: np.ndarray | None = None,
            extras: Mapping[str, JsonValue] | None = None) -> None:
        """Log one frame of ``p2ag run`` at ``world/camera`` (timeline ``frame``, and ``stamp`` when known)."""
        self.rec.set_time("frame", sequence=self.count)
        if extras and "stamp_ns" in extras:
            self.rec.set_time("stamp", timestamp=np.datetime64(int(extras["stamp_ns"]), "ns"))
        self.count += 1
        log_view(self.rec, frame, observations, entity="world/camera")

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self.rec.disconnect()
        finally:
            if self._tmp.exists():
                self._tmp.unlink()


def log_view(rec: "rr.RecordingStream", frame: Frame, observations: Sequence[FruitObservation] = (), entity: str = "world/camera",
             point_stride: int = 4, max_points: int = 50_000) -> None:
    """One view: camera pose, pinhole, image, depth, back-projected points and the fruits it saw.

    Without ``T_base_cam`` the camera sits at the origin. Points are every ``point_stride``-th pixel
    of the depth (at most ``max_points``), in the camera frame under the camera's transform.
    """
    rr = _rr()
    cam = frame.camera
    T = frame.T_base_cam if frame.T_base_cam is not None else np.eye(4)
    rec.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    rec.log(f"{entity}/image", rr.Pinhole(image_from_camera=cam.K, resolution=[cam.width, cam.height],
                                          camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1))
    rec.log(f"{entity}/image", rr.Image(frame.rgb))
    if frame.depth_m is not None:
        rec.log(f"{entity}/image/depth", rr.DepthImage(np.nan_to_num(frame.depth_m, nan=0.0), meter=1.0))
        s = max(1, int(point_stride))
        sub = np.zeros_like(frame.depth_m, dtype=bool)
        sub[::s, ::s] = True
        d = frame.depth_m
        valid = sub & np.isfinite(d) & (d > 0)
        pts = depth_to_points(d, cam, valid)
        cols = frame.rgb[valid]
        if len(pts) > max_points:
            keep = np.linspace(0, len(pts) - 1, max_points).astype(int)
            pts, cols = pts[keep], cols[keep]
        rec.log(f"{entity}/points", rr.Points3D(pts, colors=cols, radii=0.002))
    obs = list(observations)
    if obs:
        boxes = np.array([o.bbox_xyxy for o in obs], dtype=np.float32)
        colours = [_colour(o.label) for o in obs]
        labels = [_caption(o.label, o.label_probs, f"#{o.id} ") for o in obs]
        rec.log(f"{entity}/image/fruits", rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYXY, colors=colours, labels=labels))
        with3d = [o for o in obs if o.xyz_camera_m is not None]
        if with3d:
            rec.log(f"{entity}/fruits", rr.Points3D(
                np.array([o.xyz_camera_m for o in with3d]), radii=[0.5 * (o.width_m or 0.02) for o in with3d],
                colors=[_colour(o.label) for o in with3d], labels=[_caption(o.label, o.label_probs, f"#{o.id} ") for o in with3d]))
        else:
            rec.log(f"{entity}/fruits", rr.Clear(recursive=False))
    else:
        rec.log(f"{entity}/image/fruits", rr.Clear(recursive=False))
        rec.log(f"{entity}/fruits", rr.Clear(recursive=False))


def log_fruits(rec: "rr.RecordingStream", fruits: Sequence[Fruit], entity: str = "world/map/fruits") -> None:
    """The map's fruits (base frame) as ellipsoids coloured by ripeness, labelled with id, label and pick probability."""
    rr = _rr()
    fruits = list(fruits)
    if not fruits:
        rec.log(entity, rr.Clear(recursive=False))
        return
    labels = []
    for f in fruits:
        text = _caption(f.label, f.label_probs, f"#{f.id} ")
        if f.pick_probability is not None:
            text += f" pick {f.pick_probability:.2f}"
        labels.append(text)
    rec.log(entity, rr.Ellipsoids3D(centers=np.array([f.center_base_m for f in fruits], dtype=np.float64),
                                    half_sizes=[[f.radius_m] * 3 for f in fruits], colors=[_colour(f.label) for f in fruits],
                                    labels=labels, fill_mode=rr.components.FillMode.Solid))


def log_plan(rec: "rr.RecordingStream", plan: HarvestPlan, entity: str = "world/plan", axis_m: float = 0.05) -> None:
    """The plan's pre-grasp and grasp poses (axes: x red, y green, z blue = approach) and the approach line."""
    rr = _rr()
    if not plan.pick:
        for part in ("pregrasp", "grasp", "approach"):
            rec.log(f"{entity}/{part}", rr.Clear(recursive=False))
        return
    poses = [("pregrasp", plan.T_base_pregrasp), ("grasp", plan.T_base_grasp)]
    for name, T in poses:
        if T is None:
            continue
        T = np.asarray(T, dtype=np.float64)
        rec.log(f"{entity}/{name}", rr.Arrows3D(origins=[T[:3, 3]] * 3, vectors=(T[:3, :3] * axis_m).T,
                                                colors=[(230, 40, 40), (40, 200, 40), (40, 80, 230)],
                                                labels=[f"{name} (fruit #{plan.fruit_id})", "", ""]))
    if plan.T_base_pregrasp is not None and plan.T_base_grasp is not None:
        a, b = np.asarray(plan.T_base_pregrasp)[:3, 3], np.asarray(plan.T_base_grasp)[:3, 3]
        rec.log(f"{entity}/approach", rr.LineStrips3D([[a, b]], colors=[(255, 255, 255)]))
