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


def test_line_of_sight_is_one_through_free_space_and_zero_behind_a_leaf():
    box = GridBox.around(np.zeros(3), np.array([0.3, 0.3, 0.3]), 0.02)
    grid = OccupancyGrid(box)
    P = box.centers().reshape(-1, 3)
    c, r = np.zeros(3), 0.03
    eyes = np.array([[-0.25, 0.0, 0.0], [0.0, -0.25, 0.0], [0.0, 0.0, 0.25]])
    unknown = grid.line_of_sight(eyes, c, r, unknown_occupancy=0.3)
    assert np.all(unknown > 0) and np.all(unknown < 0.05)  # about ten unknown voxels passed: 0.7 ** 10
    grid.log_odds[:] = -1.0  # all free
    grid.log_odds[np.linalg.norm(P - c, axis=1) < r] = 2.0  # the fruit's own voxels do not hide it
    assert np.allclose(grid.line_of_sight(eyes, c, r), 1.0)
    # a leaf 12 cm in front of the fruit, 10 cm wide, on the first eye's line
    leaf = (np.abs(P[:, 0] + 0.12) < 0.011) & (np.abs(P[:, 1]) < 0.05) & (np.abs(P[:, 2]) < 0.05)
    grid.log_odds[leaf] = 2.0
    assert np.allclose(grid.line_of_sight(eyes, c, r), [0.0, 1.0, 1.0])
    # half the rays pass a narrow leaf beside the centre line: ring rays on the +y side are blocked
    grid.log_odds[leaf] = -1.0
    half = (np.abs(P[:, 0] + 0.12) < 0.011) & (P[:, 1] > 0.0) & (P[:, 1] < 0.05) & (np.abs(P[:, 2]) < 0.05)
    grid.log_odds[half] = 2.0
    los = grid.line_of_sight(eyes[:1], c, r, n_ring=8)[0]
    assert 0.2 < los < 0.8
    assert grid.line_of_sight(np.array([[0.0, 0.0, 0.035]]), c, r)[0] == 0.0  # an eye inside the fruit sees nothing
