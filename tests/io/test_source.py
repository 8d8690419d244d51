"""The frame source seam: a frame folder and a bag both satisfy p2ag.io.source.FrameSource."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.io.frames import FrameFolder, FrameFolderWriter
from p2ag.io.source import FrameSource
from p2ag.synthetic import example_scene


def test_frame_folder_and_bag_are_frame_sources(tmp_path):
    frame, _, _ = example_scene(0, 96, 72)
    w = FrameFolderWriter(tmp_path / "frames", frame.camera)
    w.add("a", frame.rgb, frame.depth_m, frame.T_base_cam)
    w.close()
    folder = FrameFolder.open(tmp_path / "frames")
    assert isinstance(folder, FrameSource)
    pytest.importorskip("rosbags")
    from p2ag.io.rosbag import BagFrames
    from p2ag.io.rosbag_write import write_frame_folder_bag

    bag = BagFrames.open(write_frame_folder_bag(tmp_path / "frames", tmp_path / "bag"))
    assert isinstance(bag, FrameSource)
    assert bag.names == ["000000"] and set(bag.extras("000000")) == {"stamp_ns", "frame_id"}
    np.testing.assert_array_equal(bag.load("000000").rgb, folder.load("a").rgb)
    assert not isinstance(object(), FrameSource)
