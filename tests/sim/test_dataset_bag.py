"""``p2ag simulate --bag``: a simulated plant as a RealSense-style ROS 2 bag that ``p2ag run --bag`` reads."""

from __future__ import annotations

import numpy as np

from p2ag.io.frames import FrameFolder
from p2ag.io.rosbag import BagFrames
from p2ag.sim.dataset import load_ground_truth, write_dataset_bag


def test_simulate_bag_matches_the_frame_folder(tmp_path):
    from rosbags.highlevel import AnyReader

    folder, bag = tmp_path / "frames", tmp_path / "plant_bag"
    summary = write_dataset_bag(bag, plants=1, seed=3, out=folder, views_per_plant=2, width=96, height=72, progress=False)
    assert summary.frames == 2 and (bag / "metadata.yaml").is_file()
    with AnyReader([bag]) as reader:
        topics = {t: (i.msgtype, i.msgcount) for t, i in reader.topics.items()}
    assert topics["/camera/color/image_raw"] == ("sensor_msgs/msg/Image", 2)
    assert topics["/camera/aligned_depth_to_color/image_raw"] == ("sensor_msgs/msg/Image", 2)
    assert topics["/camera/color/camera_info"] == ("sensor_msgs/msg/CameraInfo", 2)
    assert topics["/tf"][0] == topics["/tf_static"][0] == "tf2_msgs/msg/TFMessage"
    frames, src = FrameFolder.open(folder), BagFrames.open(bag)
    order = list(load_ground_truth(folder)["views"])  # the bag holds the views in the order they were taken
    assert len(order) == len(src.names) == 2 and src.camera == frames.camera
    for name, bag_name in zip(order, src.names):
        a, b = frames.load(name), src.load(bag_name)
        np.testing.assert_array_equal(b.rgb, a.rgb)
        np.testing.assert_array_equal(b.depth_m, a.depth_m)
        np.testing.assert_allclose(b.T_base_cam, a.T_base_cam, atol=1e-9)  # base_link -> camera_link -> optical frame


def test_simulate_bag_alone_leaves_no_frame_folder(tmp_path, run_cli):
    res = run_cli("simulate", "--bag", tmp_path / "b", "--plants", "1", "--views-per-plant", "1", "--width", "64", "--height", "48")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["b.mcap", "metadata.yaml"]
    res = run_cli("simulate", "--bag", tmp_path / "b", "--plants", "1")
    assert res.returncode == 2 and "already exists" in res.stderr and len(res.stderr.strip().splitlines()) == 1
