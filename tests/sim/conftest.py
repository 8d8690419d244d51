"""Fixtures of the simulator tests: one small world and one small simulated folder per session."""

from __future__ import annotations

import math


import numpy as np  # noqa: E402
import pytest  # noqa: E402

SMALL = (160, 120)


@pytest.fixture(scope="session")
def small_camera():
    from p2ag.types import CameraIntrinsics

    return CameraIntrinsics.from_fov(SMALL[0], SMALL[1], math.radians(58.0))


@pytest.fixture(scope="session")
def world():
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    w = SimWorld(generate_plant(11), scene_seed=11, neighbours=True, max_size=(320, 240))
    yield w
    w.close()


@pytest.fixture(scope="session")
def sim_folder(tmp_path_factory):
    """Two plants, four quarter-sphere views each at 320x240, ideal depth."""
    from p2ag.sim.dataset import write_dataset

    out = tmp_path_factory.mktemp("sim") / "plants"
    write_dataset(out, plants=2, seed=5, width=320, height=240, progress=False)
    return out


def ray_ellipsoid_radial_distance(points_base: np.ndarray, fruit: dict) -> np.ndarray:
    """Radial distance (>= the true distance) of base-frame points from a ground-truth fruit's surface."""
    c = np.asarray(fruit["center_base_m"])
    R = np.asarray(fruit["R_base_fruit"])
    r = np.asarray(fruit["radii_m"])
    y = (np.asarray(points_base) - c) @ R
    s = np.linalg.norm(y / r, axis=-1)
    return np.linalg.norm(y, axis=-1) * np.abs(1.0 - 1.0 / s)
