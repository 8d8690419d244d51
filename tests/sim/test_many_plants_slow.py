"""Slow: ground truth stays self-consistent over many plants, random viewpoints and every depth mode."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from p2ag.geometry.transforms import apply_transform, invert_transform
from p2ag.io.frames import FrameFolder

from .conftest import ray_ellipsoid_radial_distance


@pytest.mark.slow
@pytest.mark.parametrize("depth", ["ideal", "noisy", "stereo"])
def test_truth_consistent_over_many_plants(tmp_path, depth):
    from p2ag.sim.dataset import write_dataset

    out = tmp_path / depth
    s = write_dataset(out, plants=5, seed=77, viewpoints="random", views_per_plant=3, depth=depth, width=320, height=240,
                      progress=False)
    assert s.frames == 15
    folder = FrameFolder.open(out)
    assert (out / "rgb_right").is_dir() == (depth == "stereo")
    gt = json.loads((out / "ground_truth.json").read_text())
    cam = folder.camera
    n_centre = n_hidden = n_depth = 0
    for name in folder.names:
        frame = folder.load(name)
        ids = cv2.imread(str(out / "masks" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        T_cam_base = invert_transform(frame.T_base_cam)
        ideal_ok = depth == "ideal"
        for fr in gt["fruits"]:
            t = fr["views"].get(name)
            if t is None or t["visible_fraction"] <= 0.5:
                continue
            mask = ids == fr["id"]
            p = apply_transform(T_cam_base, np.array(fr["center_base_m"]))
            u, v = cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy
            ys, xs = np.nonzero(mask)
            hull = cv2.convexHull(np.column_stack([xs, ys]).astype(np.float32))
            assert cv2.pointPolygonTest(hull, (float(u), float(v)), True) >= -1.0
            n_centre += 1
            n_hidden += not t["center_visible"]
            uc, vc = int(round(xs.mean())), int(round(ys.mean()))
            if ideal_ok and mask[vc, uc]:
                z = frame.depth_m[vc, uc]
                ray = np.array([(uc - cam.cx) / cam.fx, (vc - cam.cy) / cam.fy, 1.0]) * z
                assert ray_ellipsoid_radial_distance(apply_transform(frame.T_base_cam, ray)[None], fr)[0] < 1.5e-3
                n_depth += 1
    assert n_centre >= 15
    assert n_hidden <= 0.2 * n_centre
    if depth == "ideal":
        assert n_depth >= 10
