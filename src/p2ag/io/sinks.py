"""The optional per-input output sinks of ``p2ag run`` (and of each ``p2ag plan`` / ``p2ag batch``
input): detections as a ROS 2 bag (MCAP), a rerun 3D recording, a live Foxglove view. Each is
checked when it is made (its extra installed, its path new) and opened by
:class:`~p2ag.io.run_output.RunOutput` once the input is checked and the folder locked."""

from __future__ import annotations

from pathlib import Path

from p2ag.extras import require
from p2ag.io.run_output import SinkFactory


def make_sinks(out_bag: Path | None, rerun_path: Path | None, base_frame: str = "base_link",
               foxglove: str | None = None) -> list[SinkFactory]:
    """The ``out_bag`` (MCAP detections), ``rerun_path`` (3D recording) and ``foxglove`` (live view) sinks of one input, checked
    now (extra installed, path new) and opened by :class:`~p2ag.io.run_output.RunOutput` later."""
    sinks: list[SinkFactory] = []
    if out_bag is not None:
        require("ros", option="out_bag")
        from p2ag.io.rosbag_write import DetectionBagWriter, check_new_bag_path

        check_new_bag_path(out_bag)
        sinks.append(lambda: DetectionBagWriter(out_bag, base_frame))
    if rerun_path is not None:
        require("rerun", option="rerun_path")
        from p2ag.io.rerun_log import RerunRecording, check_rrd_path

        check_rrd_path(rerun_path)
        sinks.append(lambda: RerunRecording(rerun_path))
    if foxglove is not None:
        require("foxglove", option="foxglove")
        from p2ag.io.foxglove_live import FoxgloveLive, parse_address

        host, port = parse_address(foxglove)
        sinks.append(lambda: FoxgloveLive(host, port, base_frame))
    return sinks
