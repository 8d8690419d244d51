"""The map never invents a position: a fused fruit lies within a bound of its observations' points.

Property tests over random partial views (few points, thin caps, a single view, stray depth
readings), the working range, and the regression case of ``make demo``'s plant 0 (a single-view
sphere fit that diverged to 1.4e7 m).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from p2ag.geometry.transforms import look_at
from p2ag.mapping.semantic_map import MapConfig, SemanticMap
from p2ag.types import CameraIntrinsics, FruitObservation

CAM = CameraIntrinsics.from_fov(640, 480, np.deg2rad(58))
RIPE = {"ripe": 0.9, "half_ripe": 0.05, "unripe": 0.03, "rotten": 0.02}
DATA = Path(__file__).parent / "data" / "demo_plant0_look.npz"


def partial_view(rng, view, T, center, radius, half_angle, n, noise, stray, oid=0):
    """What a camera at ``T`` sees of a sphere: a cap of ``half_angle`` around the point facing it,
    ``n`` points with depth noise, and a share ``stray`` of readings from far behind (holes,
    mismatches of a stereo camera)."""
    eye = T[:3, 3]
    to_cam = (eye - center) / np.linalg.norm(eye - center)
    # uniform on the cap: cos(polar angle) uniform in [cos(half_angle), 1] around to_cam
    u = rng.uniform(np.cos(half_angle), 1.0, size=n)
    phi = rng.uniform(0, 2 * np.pi, size=n)
    a = np.cross(to_cam, [0.0, 0.0, 1.0] if abs(to_cam[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(to_cam, a)
    s = np.sqrt(1 - u**2)
    d = u[:, None] * to_cam + s[:, None] * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)
    P = center + radius * d
    rays = (P - eye) / np.linalg.norm(P - eye, axis=1, keepdims=True)
    P = P + rays * rng.normal(scale=noise, size=(len(P), 1))
    k = int(round(stray * len(P)))
    if k:
        P[:k] = eye + rays[:k] * rng.uniform(0.5, 1.1, size=(k, 1)) * np.linalg.norm(center - eye) * 2
    surface = center + radius * to_cam
    depth = float(np.linalg.norm(surface - eye))
    width = 2 * radius * np.sin(min(half_angle, np.pi / 2)) * rng.uniform(0.85, 1.1)
    return FruitObservation(id=oid, view=view, bbox_xyxy=np.zeros(4), score=0.9, area_px=float(max(n, 1) * 3),
                            centroid_px=np.zeros(2), depth_m=depth, depth_source="centroid", valid_depth_px=max(n, 1) * 3,
                            xyz_base_m=surface, width_m=width, points_base_m=P, label="ripe", label_probs=RIPE)


def assert_bounded(smap: SemanticMap):
    cfg = smap.config
    for f in smap.fruits():
        assert np.all(np.isfinite(f.center_base_m)) and np.isfinite(f.radius_m)
        dists = []
        for o in f.observations:
            P = o.points_base_m if o.points_base_m is not None and len(o.points_base_m) else o.xyz_base_m[None]
            dists.append(float(np.min(np.linalg.norm(np.asarray(P) - f.center_base_m, axis=1))))
        # within the bound of at least one observation (all of them when the fused centre was kept) and 5 cm
        assert min(dists) <= cfg.bound_m(f.radius_m, max(o.depth_m for o in f.observations)) + 1e-9, dists
        assert min(dists) <= 0.05
        assert abs(f.dist_to_points_m - min(dists)) < 1e-9


EYES = {"left": [0.15, 0.3, 0.8], "centre": [0.15, 0.0, 0.8], "right": [0.15, -0.3, 0.8], "top": [0.2, 0.0, 1.15]}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n_views=st.integers(1, 4), half_angle=st.floats(0.05, 1.4),
       n=st.integers(0, 300), noise=st.floats(0.0, 0.006), stray=st.floats(0.0, 0.4), radius=st.floats(0.012, 0.045))
def test_fused_fruit_stays_near_its_points(seed, n_views, half_angle, n, noise, stray, radius):
    rng = np.random.default_rng(seed)
    center = np.array([0.55, 0.0, 0.82]) + rng.uniform(-0.08, 0.08, size=3)
    m = SemanticMap()
    for name in list(EYES)[:n_views]:
        T = look_at(np.array(EYES[name]), center)
        obs = partial_view(rng, name, T, center, radius, half_angle, max(n, 1), noise, stray)
        m.add(name, [obs], T_base_cam=T, camera=CAM)
    assert_bounded(m)
    for f in m.fruits():
        # without stray readings the centre is also near the truth
        if stray == 0.0 and noise < 0.003:
            assert np.linalg.norm(f.center_base_m - center) < radius + 0.02


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), half_angle=st.floats(0.02, 0.25))
def test_thin_single_view_patch_falls_back_to_the_surface(seed, half_angle):
    """A patch too small for its curvature to show is near-planar: the centre is the surface point
    pushed back along the ray by half the width, never a diverged fit."""
    rng = np.random.default_rng(seed)
    center = np.array([0.55, 0.02, 0.82])
    T = look_at(np.array(EYES["centre"]), center)
    obs = partial_view(rng, "centre", T, center, 0.03, half_angle, 200, 0.002, 0.0)
    m = SemanticMap()
    m.add("centre", [obs], T_base_cam=T, camera=CAM)
    f = m.fruits()
    assert len(f) <= 1
    for fr in f:
        assert fr.per_view["centre"]["fit"] != "fit"
        ray = (obs.xyz_base_m - T[:3, 3]) / np.linalg.norm(obs.xyz_base_m - T[:3, 3])
        assert np.allclose(fr.center_base_m, obs.xyz_base_m + ray * fr.radius_m)
    assert_bounded(m)


def test_depth_outside_the_working_range_is_not_mapped_and_says_why():
    rng = np.random.default_rng(0)
    c_far = np.array([2.6, 0.0, 0.8])
    T = look_at(np.array(EYES["centre"]), c_far)
    far = partial_view(rng, "centre", T, c_far, 0.03, 0.9, 100, 0.0, 0.0, oid=3)
    near = partial_view(rng, "centre", T, np.array([0.55, 0.0, 0.8]), 0.03, 0.9, 100, 0.0, 0.0, oid=4)
    m = SemanticMap(MapConfig(working_range_m=(0.15, 1.2)))
    m.add("centre", [far, near], T_base_cam=T, camera=CAM)
    assert len(m.fruits()) == 1
    assert m.unplaced == [far]
    assert "working range" in far.not_mapped and near.not_mapped is None
    assert "not_mapped" in far.to_json() and "not_mapped" not in near.to_json()
    data = m.to_json()
    assert data["unplaced"][0]["id"] == 3 and "working range" in data["unplaced"][0]["not_mapped"]


def demo_plant0():
    z = np.load(DATA)
    meta = json.loads(str(z["meta"]))
    cam = CameraIntrinsics(**{k: meta["camera"][k] for k in ("fx", "fy", "cx", "cy", "width", "height")})
    views: dict[str, tuple[np.ndarray, list[FruitObservation]]] = {}
    for o in meta["observations"]:
        T = np.array(o["T_base_cam"])
        obs = FruitObservation(id=o["id"], view=o["view"], bbox_xyxy=np.zeros(4), score=o["score"], area_px=o["area_px"],
                               centroid_px=np.zeros(2), depth_m=o["depth_m"], depth_source="centroid",
                               valid_depth_px=o["valid_depth_px"], xyz_base_m=np.array(o["xyz_base_m"]), width_m=o["width_m"],
                               points_base_m=z[f"points_{o['k']}"].astype(float), label=o["label"], label_probs=o["label_probs"])
        views.setdefault(o["view"], (T, []))[1].append(obs)
    return cam, views, np.array(meta["gt_centers"]), np.array(meta["gt_radii"])


def test_demo_plant0_regression():
    """``make demo``'s plant 0 (15 fruit; YOLACT + classifier, ideal depth): the old map held 21
    fruit, one at 1.4e7 m and five 1-3 m behind the plant."""
    cam, views, gt_c, gt_r = demo_plant0()
    m = SemanticMap()
    for name, (T, obs) in views.items():
        m.add(name, obs, T_base_cam=T, camera=cam)
    fruits = m.fruits()
    assert_bounded(m)
    assert len(fruits) <= 18
    for f in fruits:  # every map fruit lies on the plant: within 20 cm of some true fruit
        assert float(np.min(np.linalg.norm(gt_c - f.center_base_m, axis=1))) < 0.2
    # the two detections at 1.8 m and 2.7 m (other rows) are left out, and say why
    far = [o for o in m.unplaced if o.depth_m > 1.2]
    assert len(far) == 2 and all("working range" in o.not_mapped for o in far)
    # every true fruit is still in the map
    found = sum(float(np.min(np.linalg.norm([f.center_base_m for f in fruits] - c, axis=1))) < r + 0.01 for c, r in zip(gt_c, gt_r))
    assert found == len(gt_c)
