"""The occupancy grid: ray casting of depth images and the expected gain of camera poses."""

from __future__ import annotations

import math

import numpy as np

from p2ag.mapping.occupancy import GridBox, OccupancyGrid
from p2ag.mapping.viewpoints import look_from
from p2ag.types import CameraIntrinsics

CAM = CameraIntrinsics.from_fov(64, 48, math.radians(58.0))


def wall_grid():
    """A grid 1 m cube around (1, 0, 0); a camera at the origin looking along +x sees a wall at x = 1."""
    box = GridBox.around(np.array([1.0, 0.0, 0.0]), np.array([0.5, 0.5, 0.5]), 0.05)
    grid = OccupancyGrid(box, step_px=2)
    T = look_from(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    depth = np.full((CAM.height, CAM.width), 1.0, np.float32)  # the optical z of the plane x = 1
    depth[:, :5] = 0.0  # no reading: nothing changes along these rays
    assert grid.integrate(depth, CAM, T) > 0
    return grid, box, T


def state_at(grid, box, p):
    i = box.flat_index(np.asarray(p, float))
    lo = grid.log_odds[int(i)]
    return "occupied" if grid.occupied[int(i)] else ("unknown" if grid.unknown[int(i)] else "free")


def test_rays_free_the_space_before_a_reading_and_occupy_its_voxel():
    grid, box, _ = wall_grid()
    assert state_at(grid, box, [0.8, 0.0, 0.0]) == "free"
    assert state_at(grid, box, [1.01, 0.0, 0.0]) == "occupied"
    assert state_at(grid, box, [1.3, 0.0, 0.0]) == "unknown"  # behind the wall
    assert state_at(grid, box, [0.55, 0.45, 0.45]) == "unknown"  # outside the field of view
    c = grid.counts()
    assert c["occupied"] > 0 and c["free"] > c["occupied"] and sum(c.values()) == grid.log_odds.size


def test_a_pose_behind_the_wall_expects_more_than_one_in_front_of_it_and_weights_count():
    grid, box, T = wall_grid()
    w = np.ones(grid.log_odds.size, np.float32)
    T_behind = look_from(np.array([1.9, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))  # looks at the unknown side
    g = grid.expected_gain(w, np.stack([T, T_behind]), CAM, rays=(8, 6))
    assert g[1] > 3 * g[0] >= 0
    # no weight where it looks: no gain
    zero = np.zeros_like(w)
    assert np.allclose(grid.expected_gain(zero, np.stack([T, T_behind]), CAM, rays=(8, 6)), 0.0)


def test_an_empty_grid_gains_most_where_the_box_is_deepest():
    box = GridBox.around(np.zeros(3), np.array([0.3, 0.3, 0.3]), 0.05)
    grid = OccupancyGrid(box)
    w = np.ones(grid.log_odds.size, np.float32)
    near = look_from(np.array([-0.5, 0.0, 0.0]), np.zeros(3))
    away = look_from(np.array([-0.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))  # looking away from the box
    g = grid.expected_gain(w, np.stack([near, away]), CAM)
    assert g[0] > 0 and g[1] == 0
