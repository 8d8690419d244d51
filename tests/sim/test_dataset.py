"""Simulated frame folders: determinism, self-consistent ground truth, COCO, frame-folder reading, CLI errors."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from p2ag.geometry.transforms import apply_transform, invert_transform
from p2ag.io.frames import FrameFolder

from .conftest import ray_ellipsoid_radial_distance


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(tmp_path):
    from p2ag.sim.dataset import write_dataset

    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        write_dataset(out, plants=1, seed=9, viewpoints="random", views_per_plant=2, depth="noisy", width=96, height=72,
                      neighbours=False, progress=False)
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb) and len(fa) > 8
    assert fa == fb
    assert not list(tmp_path.glob(".*tmp*"))  # nothing left beside the targets


def test_folder_reads_as_frames_and_truth_agrees(sim_folder):
    folder = FrameFolder.open(sim_folder)
    gt = json.loads((sim_folder / "ground_truth.json").read_text())
    assert folder.names == sorted(gt["views"]) == [f"p00{i}_{v}" for i in range(2) for v in ("centre", "left", "right", "top")]
    cam = folder.camera
    checked_centre = checked_depth = strict_hits = 0
    for name in folder.names:
        frame = folder.load(name)
        assert np.allclose(frame.T_base_cam, np.array(gt["views"][name]["T_base_cam"]), atol=1e-8)
        ids = cv2.imread(str(sim_folder / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        assert ids.dtype == np.uint16 and ids.shape == (cam.height, cam.width)
        T_cam_base = invert_transform(frame.T_base_cam)
        for fr in gt["fruits"]:
            t = fr["views"].get(name)  # only the views of the fruit's own plant
            if t is None:
                continue
            mask = ids == fr["id"]
            assert t["area_px"] == int(mask.sum())
            if t["area_px"]:
                ys, xs = np.nonzero(mask)
                assert t["bbox_xyxy"] == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
            if t["visible_fraction"] > 0.5:
                p = apply_transform(T_cam_base, np.array(fr["center_base_m"]))
                u, v = cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy
                assert np.allclose(t["center_px"], [u, v], atol=1e-2)
                # inside the fruit's outline (the convex hull of its visible pixels: a thin stem
                # or a neighbour in front may hide the very centre pixel) ...
                pts = np.column_stack([xs, ys]).astype(np.float32)
                hull = cv2.convexHull(pts)
                assert cv2.pointPolygonTest(hull, (float(u), float(v)), True) >= -1.0, (name, fr["id"])
                # ... and in the mask itself unless ground truth says the centre is hidden
                hit = bool(mask[int(round(v)), int(round(u))])
                assert hit == t["center_visible"]
                strict_hits += hit
                checked_centre += 1
                uc, vc = int(round(xs.mean())), int(round(ys.mean()))
                if mask[vc, uc]:
                    # the depth PNG (mm) at the mask centroid lies on the fruit's surface along that ray
                    z = frame.depth_m[vc, uc]
                    ray = np.array([(uc - cam.cx) / cam.fx, (vc - cam.cy) / cam.fy, 1.0]) * z
                    pb = apply_transform(frame.T_base_cam, ray)
                    assert ray_ellipsoid_radial_distance(pb[None], fr)[0] < 1e-3 + 0.5e-3  # 1 mm + PNG rounding
                    checked_depth += 1
    assert checked_centre >= 8 and checked_depth >= 8
    assert strict_hits >= 0.85 * checked_centre


def test_coco_file_loads_and_matches_masks(sim_folder):
    from pycocotools import mask as mask_utils
    from pycocotools.coco import COCO

    coco = COCO(str(sim_folder / "annotations.json"))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == ["ripe", "half_ripe", "unripe", "rotten"]
    gt = json.loads((sim_folder / "ground_truth.json").read_text())
    classes = {f["id"]: f["class"] for f in gt["fruits"]}
    n = 0
    for img in coco.loadImgs(coco.getImgIds()):
        name = img["file_name"].split("/")[-1][:-4]
        ids = cv2.imread(str(sim_folder / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        present = set(np.unique(ids)) - {0}
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        assert {a["fruit_id"] for a in anns} == present
        for a in anns:
            assert a["iscrowd"] == 0
            assert np.array_equal(coco.annToMask(a).astype(bool), ids == a["fruit_id"])
            assert coco.loadCats(a["category_id"])[0]["name"] == classes[a["fruit_id"]]
            assert a["area"] == float(mask_utils.area(a["segmentation"]))
            n += 1
    assert n > 5


def test_measure_on_ground_truth_masks_is_within_5mm(sim_folder):
    measure_mod = pytest.importorskip("p2ag.geometry.measure")
    from p2ag.types import Instances

    folder = FrameFolder.open(sim_folder)
    gt = json.loads((sim_folder / "ground_truth.json").read_text())
    fruits = {f["id"]: f for f in gt["fruits"]}
    n = 0
    for name in folder.names:
        frame = folder.load(name)
        ids = cv2.imread(str(sim_folder / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        keep = [fid for fid, f in fruits.items() if name in f["views"] and f["views"][name]["visible_fraction"] > 0.7]
        if not keep:
            continue
        inst = Instances.from_masks(np.stack([ids == fid for fid in keep]))
        obs = measure_mod.measure(inst, frame.depth_m, frame.camera, frame.T_base_cam, view=name)
        for fid, o in zip(keep, obs):
            assert o.xyz_base_m is not None
            assert ray_ellipsoid_radial_distance(o.xyz_base_m[None], fruits[fid])[0] < 5e-3
            pts = getattr(o, "points_base_m", None)
            if pts is not None and len(pts):
                assert np.percentile(ray_ellipsoid_radial_distance(pts, fruits[fid]), 95) < 5e-3
            n += 1
    assert n >= 8


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "p2ag.cli", "simulate", *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, fault", [
    (["--plants", "0"], "--plants must be at least 1"),
    (["--plants", "1", "--views-per-plant", "5"], "quarter sphere has 4 viewpoints"),
    (["--plants", "1", "--depth", "lidar"], "--depth must be one of"),
    (["--plants", "1", "--width", "8"], "--width must be between"),
])
def test_cli_rejects_impossible_arguments(tmp_path, args, fault):
    r = _cli("--out", tmp_path / "o", *args)
    assert r.returncode == 2
    assert fault in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_refuses_non_empty_and_unwritable_folders(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("keep me")
    r = _cli("--out", tmp_path / "full", "--plants", "1")
    assert r.returncode == 2 and "not empty" in r.stderr
    assert (tmp_path / "full" / "x.txt").read_text() == "keep me"
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        r = _cli("--out", ro / "sim", "--plants", "1")
        if r.returncode == 0:  # running as root: permissions are not enforced; /proc refuses everyone
            r = _cli("--out", "/proc/p2ag-sim-test", "--plants", "1")
        assert r.returncode == 2 and "cannot create the output folder" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    finally:
        ro.chmod(0o700)


def test_cli_names_the_fix_when_gl_fails(tmp_path):
    env_cmd = [sys.executable, "-m", "p2ag.cli", "simulate", "--out", str(tmp_path / "o"), "--plants", "1", "--width", "32", "--height", "24"]
    import os

    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    r = subprocess.run(env_cmd, capture_output=True, text=True, timeout=120, env=env)
    if r.returncode == 0:
        pytest.skip("osmesa is installed here, so the GL context does not fail")
    assert r.returncode == 2, r.stderr
    assert "MUJOCO_GL=egl" in r.stderr and "libosmesa6" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob(".*"))


def test_ground_truth_carries_each_fruits_ripening(sim_folder):
    from p2ag.sim.ripening import USDA_STAGES, laboro_class, usda_stage

    gt = json.loads((sim_folder / "ground_truth.json").read_text())
    assert gt["fruits"]
    for f in gt["fruits"]:
        assert 0.0 <= f["maturity"] <= 1.0 and 0.0 <= f["coloured_share"] <= 1.0
        assert f["usda_stage"] in USDA_STAGES and f["usda_stage"] == usda_stage(f["coloured_share"])
        assert f["class"] == "rotten" or f["class"] == laboro_class(f["coloured_share"])
