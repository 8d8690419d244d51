"""``p2ag run``: one input (a frame folder, a ROS bag, a RealSense camera or its recording) through
the pipeline (:mod:`p2ag.pipeline`, :mod:`p2ag.stream`), with the optional output sinks
(:mod:`p2ag.io.sinks`). Every option is checked before anything is written."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from p2ag.errors import InputError
from p2ag.extras import require
from p2ag.io.sinks import make_sinks
from p2ag.pipeline import RunOptions, RunSummary, run_frame_folder, run_frames
from p2ag.stream import StreamSummary, check_stream_options, run_stream

if TYPE_CHECKING:
    from typing_extensions import Unpack


def check_input_options(frames_dir: Path | None, bag: Path | None, rgb_topic: str | None = None,
                        depth_topic: str | None = None, camera_info_topic: str | None = None,
                        base_frame: str | None = None, max_dt_s: float | None = None) -> None:
    """Exactly one of ``--frames`` / ``--bag``; the bag's options only with ``--bag``."""
    if (frames_dir is None) == (bag is None):
        raise InputError("give exactly one input: --frames DIR, --bag BAG, --realsense [SERIAL] or --realsense-file FILE")
    if frames_dir is not None:
        given = [f for f, v in (("--rgb-topic", rgb_topic), ("--depth-topic", depth_topic), ("--camera-info-topic", camera_info_topic),
                                ("--base-frame", base_frame), ("--max-dt", max_dt_s)) if v is not None]
        if given:
            raise InputError(f"{', '.join(given)}: only with --bag")


def run_command(
    out_dir: Path,
    frames_dir: Path | None = None,
    bag: Path | None = None,
    rgb_topic: str | None = None,
    depth_topic: str | None = None,
    camera_info_topic: str | None = None,
    base_frame: str | None = None,
    max_dt_s: float | None = None,
    depth_camera_info_topic: str | None = None,
    out_bag: Path | None = None,
    rerun_path: Path | None = None,
    allow_corrupt_jpeg: bool = False,
    foxglove: str | None = None,
    **run_kwargs: Unpack[RunOptions],
) -> RunSummary:
    """``p2ag run``: a frame folder (``--frames``) or a ROS bag (``--bag``), with the optional
    ``--out-bag`` (MCAP detections) and ``--rerun`` (3D recording) outputs. Everything is checked
    before anything is written."""
    check_input_options(frames_dir, bag, rgb_topic, depth_topic, camera_info_topic, base_frame, max_dt_s)
    if frames_dir is not None and depth_camera_info_topic is not None:
        raise InputError("--depth-camera-info-topic: only with --bag")
    if bag is not None:
        require("ros", "p2ag run --bag")
    sinks = make_sinks(out_bag, rerun_path, base_frame or "base_link", foxglove)
    if frames_dir is not None:
        return run_frame_folder(frames_dir, out_dir, allow_corrupt_jpeg=allow_corrupt_jpeg, sinks=sinks, **run_kwargs)
    from p2ag.io.rosbag import DEFAULT_MAX_DT_S, BagFrames

    source = BagFrames.open(bag, rgb_topic, depth_topic, camera_info_topic, base_frame or "base_link",
                            DEFAULT_MAX_DT_S if max_dt_s is None else max_dt_s, depth_camera_info_topic=depth_camera_info_topic)
    return run_frames(source, out_dir, sinks=sinks, input_path=Path(bag), **run_kwargs)


def run_realsense(out_dir: Path, serial: str | None = None, file: Path | None = None, *, align: str = "librealsense",
                  all_frames: bool = False, width: int = 640, height: int = 480, fps: int = 30, **kwargs: Any) -> StreamSummary:
    """``p2ag run --realsense [SERIAL]`` (live) or ``--realsense-file FILE`` (playback): one code path."""
    from p2ag.io.realsense import RealSenseSource

    check_stream_options(kwargs.get("max_frames"), kwargs.get("duration_s"))
    if file is not None:
        source = RealSenseSource.open_file(file, align=align, all_frames=all_frames)
    else:
        source = RealSenseSource.open_device(serial, width, height, fps, align=align)
    return run_stream(source, out_dir, input_path=None, **kwargs)


def check_realsense_inputs(serial: str | None, file: Path | None, **others: Any) -> None:
    """``--realsense`` or ``--realsense-file``, alone: no other input and none of the bag's options."""
    if serial is not None and file is not None:
        raise InputError("give exactly one input: --realsense [SERIAL] or --realsense-file FILE, not both")
    inputs = [f"--{k.replace('_', '-')}" for k in ("frames", "bag") if others.get(k) is not None]
    if inputs:
        raise InputError(f"give exactly one input: {', '.join(inputs)} and --realsense{'-file' if file else ''} were given")
    given = [f"--{k.replace('_', '-')}" for k, v in others.items() if v is not None and k not in ("frames", "bag")]
    if given:
        raise InputError(f"{', '.join(given)}: only with --bag or --frames, not with a RealSense stream")
