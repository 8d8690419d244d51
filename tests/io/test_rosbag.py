"""ROS bags in and out (``p2ag run --bag``, ``--out-bag``), on bags the tests write themselves with rosbags."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from p2ag.errors import InputError
from p2ag.geometry.transforms import apply_transform, invert_transform, make_transform, rot_z
from p2ag.io.frames import FrameFolderWriter
from p2ag.io.rosbag import BagFrames, TfBuffer, matrix_to_quat_xyzw, pair_by_stamp, quat_slerp, read_bag_frames
from p2ag.io.rosbag_write import (CAMERA_INFO_TOPIC, DEPTH_TOPIC, FIRST_STAMP_NS, OPTICAL_FRAME, RGB_TOPIC, BagWriter, Msgs,
                                  write_frames_bag)
from p2ag.commands.run import run_command
from p2ag.pipeline import run_frame_folder, run_frames
from p2ag.synthetic import R_BASE_CAM_FORWARD, Sphere, render_spheres
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics.from_fov(320, 240, math.radians(58.0))
# fruit fixed in the robot-base frame; the camera moves past them
FRUIT_BASE = [((0.60, 0.10, 0.85), 0.035, "ripe"), ((0.65, -0.08, 0.72), 0.030, "half_ripe"), ((0.72, 0.02, 0.95), 0.040, "ripe")]
RUN = dict(segmenter="classical", classify=False, overlays=False, log=lambda m: None)


def camera_pose(i: int) -> np.ndarray:
    """The camera slides along base y and yaws a little from frame to frame."""
    R = rot_z(0.05 * (i - 1)) @ R_BASE_CAM_FORWARD
    return make_transform(R, (0.0, 0.03 * (i - 1), 0.82))


def frames_of_scene(n: int = 3):
    frames = []
    for i in range(n):
        T = camera_pose(i)
        T_cam_base = invert_transform(T)
        spheres = [Sphere(tuple(apply_transform(T_cam_base, c)), r, lab) for c, r, lab in FRUIT_BASE]
        frame, _ = render_spheres(spheres, CAM, seed=i, T_base_cam=T, name=f"f{i}")
        frames.append(frame)
    return frames


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    frames = frames_of_scene()
    folder = root / "folder"
    w = FrameFolderWriter(folder, CAM)
    for i, f in enumerate(frames):
        w.add(f"{i:06d}", f.rgb, f.depth_m, f.T_base_cam)
    w.close()
    bag = write_frames_bag(frames, root / "bag_mcap")
    return root, frames, folder, bag


def fruits_by_frame(out: Path) -> dict[str, list[dict]]:
    return {p.stem: json.loads(p.read_text())["fruits"] for p in sorted(out.glob("[0-9]*.json"))}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_gives_the_same_3d_positions_as_the_folder(scene, tmp_path, storage):
    root, frames, folder, bag = scene
    if storage == "sqlite3":
        bag = write_frames_bag(frames, tmp_path / "bag_sqlite", storage="sqlite3")
    run_frame_folder(folder, tmp_path / "from_folder", **RUN)
    source = BagFrames.open(bag)
    assert source.names == ["000000", "000001", "000002"] and source.has_depth and len(source.poses) == 3
    assert (source.rgb_topic, source.depth_topic, source.camera_info_topic) == (RGB_TOPIC, DEPTH_TOPIC, CAMERA_INFO_TOPIC)
    run_frames(source, tmp_path / "from_bag", **RUN)
    a, b = fruits_by_frame(tmp_path / "from_folder"), fruits_by_frame(tmp_path / "from_bag")
    assert a.keys() == b.keys() == {"000000", "000001", "000002"}
    for name in a:
        assert len(a[name]) == len(b[name]) == 3
        for fa, fb in zip(a[name], b[name]):
            np.testing.assert_allclose(fb["xyz_camera_m"], fa["xyz_camera_m"], atol=1e-6)
            np.testing.assert_allclose(fb["xyz_base_m"], fa["xyz_base_m"], atol=1e-5)
    rec = json.loads((tmp_path / "from_bag" / "000001.json").read_text())
    assert rec["stamp_ns"] == FIRST_STAMP_NS + 1_000_000_000 and rec["frame_id"] == OPTICAL_FRAME
    # the plain function gives the same frames
    listed = read_bag_frames(bag)
    assert [f.name for f in listed] == source.names
    np.testing.assert_array_equal(listed[2].rgb, frames[2].rgb)
    np.testing.assert_allclose(listed[2].T_base_cam, frames[2].T_base_cam, atol=1e-9)


def test_cli_out_bag_detections_sit_on_the_fruit(scene, tmp_path, run_cli):
    _, frames, _, bag = scene
    out, out_bag, rrd = tmp_path / "out", tmp_path / "det_bag", tmp_path / "cycle.rrd"
    res = run_cli("run", "--bag", bag, "--out", out, "--segmenter", "classical", "--out-bag", out_bag, "--rerun", rrd)
    assert res.returncode == 0, res.stderr
    assert (out_bag / "metadata.yaml").is_file() and (out_bag / f"{out_bag.name}.mcap").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary leftovers
    blob = rrd.read_bytes()
    assert blob[:4] == b"RRF2" and b"world/camera/points" in blob and b"world/camera/fruits" in blob
    centres = np.array([c for c, _, _ in FRUIT_BASE])
    radii = np.array([r for _, r, _ in FRUIT_BASE])
    seen = {}
    with AnyReader([out_bag]) as reader:  # no default type store: vision_msgs must be embedded in the MCAP
        assert {t: i.msgtype for t, i in reader.topics.items()} == {
            "/p2ag/detections_3d": "vision_msgs/msg/Detection3DArray", "/p2ag/detections_2d": "vision_msgs/msg/Detection2DArray",
            "/p2ag/markers": "visualization_msgs/msg/MarkerArray", "/p2ag/overlay": "sensor_msgs/msg/Image"}
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t, msg))
    stamps = [FIRST_STAMP_NS + i * 1_000_000_000 for i in range(3)]
    for topic in ("/p2ag/detections_3d", "/p2ag/detections_2d", "/p2ag/markers", "/p2ag/overlay"):
        assert [t for t, _ in seen[topic]] == stamps, topic
    for i, (_, arr) in enumerate(seen["/p2ag/detections_3d"]):
        assert arr.header.frame_id == "base_link"
        assert len(arr.detections) == 3
        hit = set()
        for det in arr.detections:
            p = det.results[0].pose.pose.position
            xyz = np.array([p.x, p.y, p.z])
            d = np.linalg.norm(centres - xyz, axis=1)
            k = int(np.argmin(d))
            assert d[k] <= radii[k] + 0.005  # on the fruit's surface, not beside it
            hit.add(k)
            assert det.results[0].hypothesis.class_id in ("ripe", "half_ripe", "unripe", "rotten")
            assert 0.0 <= det.results[0].hypothesis.score <= 1.0
            assert det.bbox.size.x == pytest.approx(2 * radii[k], rel=0.15)
            c = det.bbox.center.position
            assert (c.x, c.y, c.z) == (p.x, p.y, p.z)
        assert hit == {0, 1, 2}
    for (_, arr2), frame in zip(seen["/p2ag/detections_2d"], frames):
        assert arr2.header.frame_id == OPTICAL_FRAME and len(arr2.detections) == 3
        for det in arr2.detections:
            u, v = int(round(det.bbox.center.position.x)), int(round(det.bbox.center.position.y))
            assert frame.depth_m[v, u] < 1.0  # the box centre is on a fruit, not on the background (1.5 m)
    markers = seen["/p2ag/markers"][0][1].markers
    assert markers[0].action == 3 and [m.type for m in markers[1:]].count(2) == 3 and [m.type for m in markers[1:]].count(9) == 3
    img = seen["/p2ag/overlay"][0][1]
    assert (img.width, img.height, img.encoding) == (CAM.width, CAM.height, "rgb8")


@pytest.mark.parametrize("rgb_enc,depth_enc", [("bgr8", "32FC1"), ("bgra8", "16UC1"), ("png", "16UC1"), ("jpeg", "32FC1")])
def test_encodings(scene, tmp_path, rgb_enc, depth_enc):
    _, frames, _, _ = scene
    bag = write_frames_bag(frames[:1], tmp_path / "b", rgb_encoding=rgb_enc, depth_encoding=depth_enc)
    src = BagFrames.open(bag)
    f = src.load("000000")
    if rgb_enc == "jpeg":
        assert np.abs(f.rgb.astype(int) - frames[0].rgb).mean() < 4
    else:
        np.testing.assert_array_equal(f.rgb, frames[0].rgb)
    tol = 0.0 if depth_enc == "32FC1" else 0.0005
    np.testing.assert_allclose(f.depth_m, frames[0].depth_m, atol=tol + 1e-7)
    assert src.rgb_topic.endswith("/compressed") == (rgb_enc in ("png", "jpeg"))


def test_pair_by_stamp():
    ms = 1_000_000
    assert pair_by_stamp([0, 100 * ms, 200 * ms], [205 * ms, 3 * ms, 130 * ms], 0.02) == [1, None, 0]
    assert pair_by_stamp([100 * ms], [85 * ms, 110 * ms], 0.02) == [1]
    assert pair_by_stamp([100 * ms], [], 0.02) == [None]


def test_depth_is_paired_by_stamp(scene, tmp_path):
    _, frames, _, _ = scene
    ms = 1_000_000
    bag = write_frames_bag(frames, tmp_path / "b", depth_stamp_offsets_ns=[0, 15 * ms, 60 * ms])
    src = BagFrames.open(bag)
    assert [d is not None for d in src.depth_for] == [True, True, False]
    assert any("1 of 3 colour frame(s) have no depth" in n for n in src.notes())
    assert src.load("000002").depth_m is None
    np.testing.assert_allclose(src.load("000001").depth_m, frames[1].depth_m, atol=0.0006)
    assert all(d is not None for d in BagFrames.open(bag, max_dt_s=0.1).depth_for)


def test_quat_slerp_halfway():
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])  # 90 deg about z
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.5), [0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)], atol=1e-12)
    np.testing.assert_allclose(quat_slerp(q0, -q1, 0.5), [0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)], atol=1e-12)


def test_tf_chain_is_interpolated_against_a_hand_computed_pose():
    s = 1_000_000_000
    tf = TfBuffer()
    # base_link -> arm (dynamic): at t=0 identity at (0,0,1); at t=2s 90 deg about z at (1,0,1)
    tf.add("base_link", "arm", 0, (0, 0, 1), (0, 0, 0, 1))
    tf.add("base_link", "arm", 2 * s, (1, 0, 1), (0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)))
    # arm -> cam (static): 0.1 m along the arm's x
    tf.add("arm", "cam", 0, (0.1, 0, 0), (0, 0, 0, 1), static=True)
    T = tf.lookup("base_link", "cam", s // 2)  # a quarter of the way: 22.5 deg, x = 0.25
    a = math.pi / 8
    expect = np.array([[math.cos(a), -math.sin(a), 0, 0.25 + 0.1 * math.cos(a)],
                       [math.sin(a), math.cos(a), 0, 0.1 * math.sin(a)],
                       [0, 0, 1, 1.0], [0, 0, 0, 1]])
    np.testing.assert_allclose(T, expect, atol=1e-12)
    np.testing.assert_allclose(tf.lookup("cam", "base_link", s // 2), invert_transform(expect), atol=1e-12)
    assert tf.lookup("base_link", "cam", 5 * s) is None  # far past the last sample
    assert tf.lookup("base_link", "elsewhere", s) is None


def _custom_bag(path: Path, frames, *, tf_samples=None, image_encoding=None, zero_info=False, with_colour=True, image_size=None):
    """A bag written message by message, for the cases write_frames_bag does not make."""
    with BagWriter(path) as bag:
        m = Msgs(bag.ts)
        for i, f in enumerate(frames):
            stamp = FIRST_STAMP_NS + i * 1_000_000_000
            info = m.camera_info(stamp, OPTICAL_FRAME, f.camera)
            if zero_info:
                info.k[:] = 0.0
            bag.write(CAMERA_INFO_TOPIC, info, stamp)
            if with_colour:
                rgb = f.rgb if image_size is None else np.zeros((image_size[1], image_size[0], 3), np.uint8)
                bag.write(RGB_TOPIC, m.image(stamp, OPTICAL_FRAME, rgb, image_encoding or "rgb8"), stamp)
            bag.write(DEPTH_TOPIC, m.image(stamp, OPTICAL_FRAME, (f.depth_m * 1000).astype("<u2"), "16UC1"), stamp)
        for parent, child, stamp, T in tf_samples or []:
            bag.write("/tf", m.tf([(parent, child, stamp, T)]), stamp)
    return path


def test_bag_pose_is_interpolated_between_tf_samples(scene, tmp_path):
    _, frames, _, _ = scene
    s = 1_000_000_000
    T0 = make_transform(R_BASE_CAM_FORWARD, (0.0, -0.1, 0.8))
    T1 = make_transform(rot_z(0.2) @ R_BASE_CAM_FORWARD, (0.0, 0.1, 0.8))
    bag = _custom_bag(tmp_path / "b", frames[:1], tf_samples=[("base_link", OPTICAL_FRAME, FIRST_STAMP_NS - s // 4, T0),
                                                              ("base_link", OPTICAL_FRAME, FIRST_STAMP_NS + 3 * s // 4, T1)])
    T = BagFrames.open(bag).poses["000000"]  # a quarter of the way from T0 to T1
    np.testing.assert_allclose(T, make_transform(rot_z(0.05) @ R_BASE_CAM_FORWARD, (0.0, -0.05, 0.8)), atol=1e-9)
    src = BagFrames.open(bag, base_frame="world")
    assert not src.poses and any("no TF chain from 'world'" in n for n in src.notes())


def test_bad_inputs_name_the_topic_or_file(scene, tmp_path):
    _, frames, _, bag = scene
    f = frames[:1]
    cases = {
        "not a bag folder": (tmp_path, "no metadata.yaml"),
        "missing colour": (_custom_bag(tmp_path / "nocolour", f, with_colour=False), "no colour image topic"),
        "zero CameraInfo": (_custom_bag(tmp_path / "zeros", f, zero_info=True),
                            f"[{CAMERA_INFO_TOPIC}]: CameraInfo has zero"),
        "size": (_custom_bag(tmp_path / "size", f, image_size=(160, 120)), f"[{RGB_TOPIC}]: image is 160x120 but CameraInfo"),
    }
    cases["unknown encoding"] = (_custom_bag(tmp_path / "yuv", f, image_encoding="yuv422"), f"[{RGB_TOPIC}]: unknown image encoding 'yuv422'")
    two = write_frames_bag(f, tmp_path / "two")
    with BagWriter(tmp_path / "two_colour") as w:  # a second colour topic beside the first
        with AnyReader([two]) as r:
            for conn, t, raw in r.messages():
                msg = r.deserialize(raw, conn.msgtype)
                w.write(conn.topic, msg, t)
                if conn.topic == RGB_TOPIC:
                    w.write("/camera/color/image_raw/compressed", Msgs(w.ts).compressed(t, OPTICAL_FRAME, f[0].rgb, "png"), t)
    cases["two colour topics"] = (tmp_path / "two_colour", "2 colour image topics (/camera/color/image_raw, "
                                  "/camera/color/image_raw/compressed) (Image rgb8/bgr8/rgba8/bgra8 or CompressedImage); set `rgb_topic`")
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"this is not a bag")
    cases["junk .bag"] = (junk, "cannot be read as a bag")
    for name, (path, text) in cases.items():
        with pytest.raises(InputError) as err:
            BagFrames.open(path)
        assert text in str(err.value) and str(path) in str(err.value), name
    mono = _custom_bag(tmp_path / "mono", f, image_encoding="rgb8")
    with pytest.raises(InputError, match=r"\[/camera/aligned_depth_to_color/image_raw\]: unknown colour image encoding '16UC1'"):
        BagFrames.open(mono, rgb_topic=DEPTH_TOPIC)
    with pytest.raises(InputError, match="exactly one input"):
        run_command(tmp_path / "o", frames_dir=tmp_path, bag=bag)
    with pytest.raises(InputError, match="exactly one input"):
        run_command(tmp_path / "o")
    with pytest.raises(InputError, match="--rgb-topic: only with --bag"):
        run_command(tmp_path / "o", frames_dir=tmp_path, rgb_topic="/x")
    assert not (tmp_path / "o").exists()


def test_cli_bad_bag_is_one_line_exit_2_and_no_output(tmp_path, run_cli, scene):
    _, frames, _, _ = scene
    bag = _custom_bag(tmp_path / "yuv", frames[:1], image_encoding="rgb8")
    out = tmp_path / "out"
    res = run_cli("run", "--bag", bag, "--rgb-topic", DEPTH_TOPIC, "--out", out, "--out-bag", tmp_path / "ob", "--segmenter", "classical")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and DEPTH_TOPIC in lines[0] and "encoding" in lines[0], res.stderr
    assert not out.exists() and not (tmp_path / "ob").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_ros1_bag_reads_like_a_ros2_bag(scene, tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    _, frames, _, _ = scene
    ts = get_typestore(Stores.ROS1_NOETIC)  # has no tf2_msgs: a recorded bag carries its definition, as here
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    path = tmp_path / "robot.bag"
    stamp = FIRST_STAMP_NS

    def header(frame_id):
        return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                                        frame_id=frame_id)

    f = frames[1]
    K = np.array([CAM.fx, 0, CAM.cx, 0, CAM.fy, CAM.cy, 0, 0, 1.0])
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    info = T["sensor_msgs/msg/CameraInfo"](header=header("/cam"), height=CAM.height, width=CAM.width, distortion_model="plumb_bob",
                                           D=np.zeros(5), K=K, R=np.eye(3).reshape(-1), P=np.zeros(12), binning_x=0, binning_y=0, roi=roi)
    rgb = T["sensor_msgs/msg/Image"](header=header("/cam"), height=CAM.height, width=CAM.width, encoding="rgb8", is_bigendian=0,
                                     step=CAM.width * 3, data=f.rgb.reshape(-1))
    depth = T["sensor_msgs/msg/Image"](header=header("/cam"), height=CAM.height, width=CAM.width, encoding="32FC1", is_bigendian=0,
                                       step=CAM.width * 4, data=f.depth_m.astype("<f4").view(np.uint8).reshape(-1))
    q, t = matrix_to_quat_xyzw(f.T_base_cam[:3, :3]), f.T_base_cam[:3, 3]
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=header("/base_link"), child_frame_id="/cam",
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
                                                   rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
    with Writer(path) as w:
        tf = T["tf2_msgs/msg/TFMessage"](transforms=[tr])
        for topic, msg in (("/cam/camera_info", info), ("/cam/image", rgb), ("/cam/depth", depth), ("/tf_static", tf)):
            conn = w.add_connection(topic, msg.__msgtype__, typestore=ts)
            w.write(conn, stamp, ts.serialize_ros1(msg, msg.__msgtype__))
    src = BagFrames.open(path)
    assert (src.rgb_topic, src.depth_topic, src.camera_info_topic) == ("/cam/image", "/cam/depth", "/cam/camera_info")
    got = src.load("000000")
    np.testing.assert_array_equal(got.rgb, f.rgb)
    np.testing.assert_array_equal(got.depth_m, f.depth_m)
    np.testing.assert_allclose(got.T_base_cam, f.T_base_cam, atol=1e-9)
    assert src.extras("000000") == {"stamp_ns": stamp, "frame_id": "cam"}


def test_out_bag_reads_with_the_mcap_library_as_foxglove_reads_it(scene, tmp_path, run_cli):
    """An independent reader (the MCAP project's own, with its ROS 2 decoder: the route Foxglove
    takes) finds every channel with its ros2msg schema embedded and decodes every message."""
    mcap_reader = pytest.importorskip("mcap.reader")
    mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")
    _, _, _, bag = scene
    out_bag = tmp_path / "det_bag"
    res = run_cli("run", "--bag", bag, "--out", tmp_path / "out", "--segmenter", "classical", "--out-bag", out_bag)
    assert res.returncode == 0, res.stderr
    with open(out_bag / f"{out_bag.name}.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 4 * 3
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg", ch.topic
            assert schema.data.strip(), ch.topic  # the message definition travels in the file
        got = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
    assert sorted(got) == ["/p2ag/detections_2d", "/p2ag/detections_3d", "/p2ag/markers", "/p2ag/overlay"]
    dets = got["/p2ag/detections_3d"]
    assert [t for t, _ in dets] == [FIRST_STAMP_NS + i * 1_000_000_000 for i in range(3)]
    assert all(d.header.frame_id == "base_link" and len(d.detections) == 3 for _, d in dets)
    hyp = dets[0][1].detections[0].results[0].hypothesis
    assert hyp.class_id in ("ripe", "half_ripe", "unripe", "rotten") and 0.0 <= hyp.score <= 1.0
    img = got["/p2ag/overlay"][0][1]
    assert (img.width, img.height, img.encoding) == (CAM.width, CAM.height, "rgb8") and len(img.data) == CAM.width * CAM.height * 3
