"""ROS 2 message types for reading and writing bags with ``rosbags`` (no ROS install).

The ROS 2 Humble type store of ``rosbags`` has ``sensor_msgs``, ``tf2_msgs`` and
``visualization_msgs``, but not ``vision_msgs``. The definitions of the ``vision_msgs`` 4.x
messages that p2ag writes are registered here from their ``.msg`` text, so every bag that
p2ag writes embeds them (MCAP schemas) and any reader can decode it.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

# vision_msgs 4.x (ROS 2 Humble and later): name -> .msg text (comments left out)
VISION_MSGS: dict[str, str] = {
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection2D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
                                   "vision_msgs/BoundingBox2D bbox\nstring id\n",
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
    "vision_msgs/msg/Detection3D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
                                   "vision_msgs/BoundingBox3D bbox\nstring id\n",
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n",
}


@functools.lru_cache(maxsize=1)
def typestore() -> "Typestore":
    """The ROS 2 Humble type store with vision_msgs 4.x registered (shared, do not modify)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


# ----------------------------------------------------------------------------- what p2ag reads of a message
# rosbags deserialises each message into a generated dataclass; these protocols name the fields
# that p2ag reads, so that the readers' signatures say what they need.
class RosMessage(Protocol):
    """Any rosbags message: its type name (``sensor_msgs/msg/Image``)."""

    __msgtype__: str


class ImageMsg(Protocol):
    """``sensor_msgs/msg/Image``."""

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


class CompressedImageMsg(Protocol):
    """``sensor_msgs/msg/CompressedImage``."""

    format: str
    data: np.ndarray


class CameraInfoMsg(Protocol):
    """``sensor_msgs/msg/CameraInfo`` (ROS 2 ``k``; a ROS 1 message has ``K`` instead)."""

    height: int
    width: int


class Vector3Msg(Protocol):
    x: float
    y: float
    z: float


class QuaternionMsg(Protocol):
    x: float
    y: float
    z: float
    w: float


class TransformMsg(Protocol):
    translation: Vector3Msg
    rotation: QuaternionMsg


class TimeMsg(Protocol):
    sec: int
    nanosec: int


class HeaderMsg(Protocol):
    stamp: TimeMsg
    frame_id: str


class TransformStampedMsg(Protocol):
    header: HeaderMsg
    child_frame_id: str
    transform: TransformMsg


class TFMessageMsg(Protocol):
    """``tf2_msgs/msg/TFMessage``."""

    transforms: list[TransformStampedMsg]
