"""``p2ag run`` end to end on RGB-D frames the test draws itself, and on bad input."""

import json
import shutil

import cv2
import numpy as np
import pytest

from p2ag.geometry.transforms import apply_transform, invert_transform
from p2ag.io.frames import FrameFolderWriter
from p2ag.synthetic import Sphere, ray_sphere_depth, render_spheres
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics.from_fov(640, 480, np.deg2rad(58))
SPHERES = [
    Sphere((-0.15, -0.05, 0.55), 0.035, "ripe"),
    Sphere((0.05, 0.08, 0.62), 0.030, "half_ripe"),
    Sphere((0.18, -0.10, 0.70), 0.040, "ripe"),
]


@pytest.fixture(scope="module")
def frame_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("frames")
    frame, ids = render_spheres(SPHERES, CAM, seed=3, name="f0")
    writer = FrameFolderWriter(root, CAM)
    writer.add("f0", frame.rgb, frame.depth_m, frame.T_base_cam)
    writer.close()
    return root, frame, ids


def true_surface_point(sphere, u, v):
    """Where the ray through pixel (u, v) first meets the sphere (camera frame)."""
    d = np.array([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, 1.0])
    c = np.asarray(sphere.center_camera_m)
    a, b = d @ d, d @ c
    t = (b - np.sqrt(b * b - a * (c @ c - sphere.radius_m**2))) / a
    return t * d


def test_run_reports_3d_centres_and_widths(frame_folder, tmp_path, run_cli):
    root, frame, ids = frame_folder
    out = tmp_path / "out"
    res = run_cli("run", "--frames", root, "--out", out, "--segmenter", "classical", "--no-classifier")
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "f0.json").read_text())
    assert data["frame"] == "f0"
    assert (out / "f0_overlay.png").is_file()
    fruits = data["fruits"]
    assert len(fruits) == len(SPHERES)
    T_cam_base = invert_transform(frame.T_base_cam)
    for sphere in SPHERES:
        c = np.asarray(sphere.center_camera_m)
        fruit = min(fruits, key=lambda f: np.linalg.norm(np.asarray(f["xyz_camera_m"]) - c))
        u, v = fruit["centroid_px"]
        truth = true_surface_point(sphere, u, v)
        got = np.asarray(fruit["xyz_camera_m"])
        assert np.linalg.norm(got - truth) <= 0.002 + 0.01 * truth[2]
        # the base-frame point is the same point, moved by T_base_cam
        np.testing.assert_allclose(apply_transform(T_cam_base, fruit["xyz_base_m"]), got, atol=1e-4)
        assert fruit["width_m"] == pytest.approx(2 * sphere.radius_m, rel=0.05)
        assert fruit["depth_source"] == "centroid"
        assert set(fruit) >= {"id", "bbox_xyxy", "score", "area_px", "centroid_px", "depth_m", "xyz_base_m"}


def test_run_without_depth_gives_null_3d(frame_folder, tmp_path, run_cli):
    root, _, _ = frame_folder
    nodepth = tmp_path / "nodepth"
    shutil.copytree(root, nodepth)
    shutil.rmtree(nodepth / "depth")
    out = tmp_path / "out"
    res = run_cli("run", "--frames", nodepth, "--out", out, "--segmenter", "classical", "--no-classifier")
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("no depth/ folder") == 1
    fruits = json.loads((out / "f0.json").read_text())["fruits"]
    assert fruits and all(f["depth_m"] is None and f["xyz_camera_m"] is None and f["width_m"] is None for f in fruits)


def _break(kind, root):
    if kind == "corrupt_rgb":
        (root / "rgb" / "f0.png").write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
        return "rgb/f0.png", "cannot be read as an image"
    if kind == "depth_size":
        cv2.imwrite(str(root / "depth" / "f0.png"), np.zeros((240, 320), np.uint16))
        return "depth/f0.png", "depth is 320x240 but rgb is 640x480"
    if kind == "depth_8bit":
        cv2.imwrite(str(root / "depth" / "f0.png"), np.zeros((480, 640), np.uint8))
        return "depth/f0.png", "16-bit"
    if kind == "no_camera":
        (root / "camera.json").unlink()
        return "camera.json", "not found"
    if kind == "bad_camera_json":
        (root / "camera.json").write_text("{not json")
        return "camera.json", "not valid JSON"
    if kind == "camera_missing_fx":
        cam = json.loads((root / "camera.json").read_text())
        del cam["fx"]
        (root / "camera.json").write_text(json.dumps(cam))
        return "camera.json", "missing camera intrinsic(s): fx"
    if kind == "camera_negative":
        cam = json.loads((root / "camera.json").read_text())
        cam["fy"] = -3
        (root / "camera.json").write_text(json.dumps(cam))
        return "camera.json", "'fy' must be a positive number"
    if kind == "empty_folder":
        for p in (root / "rgb").iterdir():
            p.unlink()
        return "rgb", "empty folder"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["corrupt_rgb", "depth_size", "depth_8bit", "no_camera", "bad_camera_json", "camera_missing_fx", "camera_negative", "empty_folder"])
def test_bad_input_exits_2_with_one_line_and_no_output(kind, frame_folder, tmp_path, run_cli):
    root, _, _ = frame_folder
    broken = tmp_path / "broken"
    shutil.copytree(root, broken)
    # a second, good frame first in order: its output must not be written either
    shutil.copy(root / "rgb" / "f0.png", broken / "rgb" / "a_good.png")
    shutil.copy(root / "depth" / "f0.png", broken / "depth" / "a_good.png")
    name, fault = _break(kind, broken)
    out = tmp_path / "out"
    res = run_cli("run", "--frames", broken, "--out", out, "--segmenter", "classical", "--no-classifier")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert name in lines[0] and fault in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists() or not any(out.iterdir())


def test_help_explains_every_option(run_cli):
    res = run_cli("run", "--help")
    assert res.returncode == 0
    for opt in ("--frames", "--out", "--segmenter", "--model", "--threads"):
        assert opt in res.stdout
    top = run_cli("--help")
    assert top.returncode == 0 and "run" in top.stdout
