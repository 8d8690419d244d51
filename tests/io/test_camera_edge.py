"""``p2ag run --bag`` on the recordings robot teams have: distorted lenses and depth in its own frame."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.geometry.distortion import Lens, distort_image
from p2ag.io.rosbag import BagFrames
from p2ag.io.rosbag_write import FIRST_STAMP_NS, BagWriter, Msgs
from p2ag.commands.run import run_command
from p2ag.pipeline import run_frames
from p2ag.synthetic import Sphere, render_spheres

from tests.io.realsense_scene import surface_error as truth_error
from tests.geometry.test_distortion_registration import CAM, DEPTH_CAM, SCENE_SPHERES, T_COLOUR_DEPTH, two_camera_scene

RUN = dict(segmenter="classical", classify=False, overlays=False, log=lambda m: None)
COLOUR_TOPIC, COLOUR_INFO = "/camera/camera/color/image_raw", "/camera/camera/color/camera_info"
DEPTH_TOPIC, DEPTH_INFO = "/camera/camera/depth/image_rect_raw", "/camera/camera/depth/camera_info"
ALIGNED_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
COLOUR_FRAME, DEPTH_FRAME = "camera_color_optical_frame", "camera_depth_optical_frame"


def write_bag(path: Path, rgb, depth_m, *, camera=None, lens: Lens | None = None, depth_topic=ALIGNED_TOPIC, depth_cam=None,
              depth_frame=COLOUR_FRAME, T_colour_depth=None) -> Path:
    """One frame the way a RealSense ROS driver records it: colour, depth and CameraInfo(s);
    /tf_static colour -> depth when ``T_colour_depth`` is given."""
    with BagWriter(path) as bag:
        m = Msgs(bag.ts)
        s = FIRST_STAMP_NS
        info = m.camera_info(s, COLOUR_FRAME, camera or CAM)
        if lens is not None:
            info.distortion_model, info.d = lens.model, np.asarray(lens.coeffs, dtype=np.float64)
        bag.write(COLOUR_INFO, info, s)
        bag.write(COLOUR_TOPIC, m.image(s, COLOUR_FRAME, rgb, "rgb8"), s)
        bag.write(depth_topic, m.image(s, depth_frame, np.rint(depth_m * 1000).astype("<u2"), "16UC1"), s)
        if depth_cam is not None:
            bag.write(depth_topic.rsplit("/", 1)[0] + "/camera_info", m.camera_info(s, depth_frame, depth_cam), s)
        if T_colour_depth is not None:
            bag.write("/tf_static", m.tf([(COLOUR_FRAME, depth_frame, s, T_colour_depth)]), s)
    return path


def fruits(out: Path) -> list[dict]:
    return json.loads((out / "000000.json").read_text())["fruits"]


def match(a: list[dict], b: list[dict], key: str) -> np.ndarray:
    """Distance from each fruit of ``a`` to the nearest of ``b`` (by ``key``)."""
    pb = np.array([f[key] for f in b])
    return np.array([np.min(np.linalg.norm(pb - np.asarray(f[key]), axis=1)) for f in a])


SPHERES = [Sphere((-0.12, -0.07, 0.5), 0.035), Sphere((0.12, 0.07, 0.55), 0.04), Sphere((0.0, 0.0, 0.6), 0.03),
           Sphere((0.15, -0.1, 0.5), 0.03), Sphere((-0.14, 0.09, 0.48), 0.032)]


def test_a_distorted_view_gives_the_centroids_of_the_undistorted_one(tmp_path):
    """k1 = -0.3 (plumb_bob): centroids within 0.5 px of the same run on the ideal view; the lens ignored is pixels off."""
    frame, _ = render_spheres(SPHERES, CAM)
    lens = Lens("plumb_bob", (-0.3, 0.0, 0.0, 0.0, 0.0))
    ideal = write_bag(tmp_path / "ideal", frame.rgb, frame.depth_m)
    rgb_d = distort_image(frame.rgb, CAM, lens)
    depth_d = distort_image(frame.depth_m, CAM, lens, nearest=True)
    distorted = write_bag(tmp_path / "distorted", rgb_d, depth_d, lens=lens)
    ignored = write_bag(tmp_path / "ignored", rgb_d, depth_d)
    outs = {}
    for name, bag in (("ideal", ideal), ("distorted", distorted), ("ignored", ignored)):
        run_frames(BagFrames.open(bag), tmp_path / f"out_{name}", **RUN)
        outs[name] = fruits(tmp_path / f"out_{name}")
    assert len(outs["ideal"]) == len(SPHERES) == len(outs["distorted"])
    err = match(outs["distorted"], outs["ideal"], "centroid_px")
    assert err.max() < 0.5, err
    assert match(outs["ignored"], outs["ideal"], "centroid_px").max() > 3.0
    err3 = match(outs["distorted"], outs["ideal"], "xyz_camera_m")
    assert err3.max() < 0.003, err3
    assert any("undistorted (plumb_bob)" in n for n in BagFrames.open(distorted).notes())


def test_an_unknown_lens_model_is_one_line(tmp_path):
    frame, _ = render_spheres(SPHERES[:1], CAM)
    bag = write_bag(tmp_path / "b", frame.rgb, frame.depth_m, lens=Lens("my_lens", (0.1, 0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(InputError, match=rf"{COLOUR_INFO}\]: distortion model 'my_lens' is not supported"):
        BagFrames.open(bag)


def surface_error(found: list[dict], spheres) -> np.ndarray:
    return np.array([truth_error(f, spheres, CAM) for f in found])


def test_depth_in_its_own_frame_is_registered_into_colour(tmp_path):
    colour, _, depth_d = two_camera_scene()
    aligned = write_bag(tmp_path / "aligned", colour.rgb, colour.depth_m)
    raw = write_bag(tmp_path / "raw", colour.rgb, depth_d, depth_topic=DEPTH_TOPIC, depth_cam=DEPTH_CAM, depth_frame=DEPTH_FRAME,
                    T_colour_depth=T_COLOUR_DEPTH)
    src = BagFrames.open(raw)
    assert src.geometry.registers and any("registered into the colour camera" in n for n in src.notes())
    depth = src.load("000000").depth_m
    assert depth.shape == (CAM.height, CAM.width)
    for name, bag in (("aligned", aligned), ("raw", raw)):
        run_frames(BagFrames.open(bag), tmp_path / f"out_{name}", **RUN)
    a, r = fruits(tmp_path / "out_aligned"), fruits(tmp_path / "out_raw")
    assert len(a) == len(r) == 3
    err_a, err_r = surface_error(a, SCENE_SPHERES), surface_error(r, SCENE_SPHERES)
    assert err_r.max() < 0.003, err_r
    assert abs(np.median(err_r) - np.median(err_a)) < 0.001  # the target: within 1 mm of renderer-aligned depth


def test_registration_errors_are_one_line(tmp_path):
    colour, _, depth_d = two_camera_scene()
    no_tf = write_bag(tmp_path / "no_tf", colour.rgb, depth_d, depth_topic=DEPTH_TOPIC, depth_cam=DEPTH_CAM, depth_frame=DEPTH_FRAME)
    with pytest.raises(InputError, match="depth is in frame 'camera_depth_optical_frame' and colour in 'camera_color_optical_frame', "
                                         "but /tf and /tf_static have no transform between them"):
        BagFrames.open(no_tf)
    no_info = write_bag(tmp_path / "no_info", colour.rgb, depth_d, depth_topic=DEPTH_TOPIC, depth_frame=DEPTH_FRAME,
                        T_colour_depth=T_COLOUR_DEPTH)
    with pytest.raises(InputError, match=r"depth is not aligned to colour .* no /camera/camera/depth/camera_info .*"
                                         "set `depth_camera_info_topic`"):
        BagFrames.open(no_info)
    with pytest.raises(InputError, match="`depth_camera_info_topic` /nope: no such topic"):
        run_command(tmp_path / "o", bag=no_info, depth_camera_info_topic="/nope", **{k: v for k, v in RUN.items() if k != "log"})
    far = np.eye(4)
    far[0, 3] = 5.0
    wrong = write_bag(tmp_path / "far", colour.rgb, depth_d, depth_topic=DEPTH_TOPIC, depth_cam=DEPTH_CAM, depth_frame=DEPTH_FRAME,
                      T_colour_depth=far)
    with pytest.raises(InputError, match="5 m long: not one camera's sensors"):
        BagFrames.open(wrong)
    assert not (tmp_path / "o").exists()
