"""Viewpoint sources: fixed spheres, random and next-best views, with the fake robot of test_loop."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.decision.grasp import GraspPlanner
from p2ag.errors import InputError
from p2ag.harvest.loop import HarvestLoop
from p2ag.harvest.policy import MapPolicy
from p2ag.harvest.viewpoints import (FixedViewpoints, NextBestView, RandomViewpoints, ViewpointSource, candidate_viewpoints,
                                     fruit_clusters, make_viewpoint_source, observe_source, plant_box, recorded_source,
                                     sphere8_viewpoints)
from p2ag.mapping.viewpoints import QUARTER_SPHERE_NAMES, quarter_sphere_viewpoints
from p2ag.types import Frame

from tests.harvest.test_loop import CAM, PLANT, FakePerception, FakeRobot, always_pick_ripe, sphere_fruits


class DepthRobot(FakeRobot):
    """The fake robot with a depth image: a wall 0.3 m in front of the camera on the image's left half."""

    def capture(self):
        depth = np.zeros((CAM.height, CAM.width), np.float32)
        depth[:, : CAM.width // 2] = 0.3
        return Frame(rgb=np.zeros((48, 64, 3), np.uint8), camera=CAM, depth_m=depth, T_base_cam=self.T.copy(), name="fake")


def test_fixed_sources_hand_out_their_views_in_order():
    src = make_viewpoint_source("quarter-sphere", PLANT)
    assert isinstance(src, ViewpointSource) and [v.name for v in src.viewpoints] == list(QUARTER_SPHERE_NAMES)
    robot = FakeRobot(sphere_fruits())
    look = observe_source(robot, FakePerception(robot), src)
    assert [c.name for c in look.captures] == list(QUARTER_SPHERE_NAMES) and look.planned_views == 0
    s8 = sphere8_viewpoints(PLANT)
    assert len(s8) == 8 and len({v.name for v in s8}) == 8 and [v.name for v in s8[:4]] == list(QUARTER_SPHERE_NAMES)
    src8 = make_viewpoint_source("sphere8", PLANT)
    assert len(observe_source(robot, FakePerception(robot), src8).captures) == 8
    assert [v.name for v in src8.viewpoints] == list(QUARTER_SPHERE_NAMES)  # the decision approaches from the four
    assert len(make_viewpoint_source("sphere8", PLANT, max_views=5).views) == 5


def test_random8_is_seeded_reachable_and_keeps_the_budget():
    robot = FakeRobot(sphere_fruits())
    names = []
    for _ in range(2):
        src = make_viewpoint_source("random8", PLANT, robot, seed=3)
        look = observe_source(robot, FakePerception(robot), src)
        names.append([c.name for c in look.captures])
    assert names[0] == names[1] and len(names[0]) == 8 and names[0][:4] == list(QUARTER_SPHERE_NAMES)
    assert len(set(names[0])) == 8
    other = observe_source(robot, FakePerception(robot), make_viewpoint_source("random8", PLANT, robot, seed=4))
    assert [c.name for c in other.captures] != names[0]


def test_nbv_plans_reachable_views_up_to_the_budget_and_never_repeats_one():
    robot = DepthRobot(sphere_fruits())
    cands = candidate_viewpoints(PLANT)
    refused = {c.name for c in cands[::2]}
    by_pose = {c.name: c.T_base_cam for c in cands}
    reach = lambda T: not any(np.allclose(T, by_pose[n]) for n in refused)  # noqa: E731
    src = NextBestView(quarter_sphere_viewpoints(PLANT), cands, plant_box(PLANT), reach, max_views=7, min_gain_m3=0.0)
    look = observe_source(robot, FakePerception(robot), src)
    names = [c.name for c in look.captures]
    assert len(names) == 7 and names[:4] == list(QUARTER_SPHERE_NAMES) and len(set(names)) == 7
    assert look.planned_views == 3 and look.planning_s > 0
    assert not set(names[4:]) & refused and all(n.startswith("nbv_") for n in names[4:])
    assert src.grid.counts()["free"] > 0 and src.grid.counts()["occupied"] > 0
    # a threshold above every gain ends the look after the initial views
    high = NextBestView(quarter_sphere_viewpoints(PLANT), cands, plant_box(PLANT), None, max_views=8, min_gain_m3=1e3)
    assert len(observe_source(robot, FakePerception(robot), high).captures) == 4


def test_nbv_weights_follow_the_fruit_seen():
    robot = DepthRobot(sphere_fruits())
    src = make_viewpoint_source("nbv", PLANT, robot)
    look = observe_source(robot, FakePerception(robot), src)
    w = src.weights(look.captures)
    centers = src.box.centers().reshape(-1, 3)
    at_fruit = w[int(np.argmin(np.linalg.norm(centers - sphere_fruits()[1][0], axis=1)))]
    far = w[int(np.argmin(np.linalg.norm(centers - (PLANT + [0.3, 0.4, 0.4]), axis=1)))]
    assert at_fruit > 0.9 and far < 0.2


def test_the_loop_takes_a_source():
    robot = DepthRobot(sphere_fruits())
    policy = MapPolicy(always_pick_ripe(), GraspPlanner(robot.grasp_config))
    src = make_viewpoint_source("nbv", PLANT, robot, max_views=6)
    loop = HarvestLoop(robot, FakePerception(robot), policy, src, max_cycles=8)
    assert set(loop.view_positions) == set(QUARTER_SPHERE_NAMES)
    run = loop.run()
    assert run.picked == 2 and run.ended == "no pick"


def test_recorded_sources_and_bad_choices():
    vps = quarter_sphere_viewpoints(PLANT)
    assert [v.name for v in recorded_source("quarter-sphere", vps).views] == list(QUARTER_SPHERE_NAMES)
    nbv = recorded_source("nbv", vps, max_views=3)
    assert isinstance(nbv, NextBestView) and nbv.max_views == 3 and len(nbv.viewpoints) == 4
    assert isinstance(recorded_source("random8", vps), RandomViewpoints)
    with pytest.raises(InputError, match="sphere8"):
        recorded_source("sphere8", vps)
    with pytest.raises(InputError, match="`viewpoints` must be one of"):
        make_viewpoint_source("octo", PLANT)
    with pytest.raises(InputError, match="`max_views` must be at least 1"):
        make_viewpoint_source("nbv", PLANT, max_views=0)
    assert isinstance(FixedViewpoints(vps), ViewpointSource)


def test_fruit_clusters_group_the_fruit_of_a_truss():
    a = np.array([0.6, 0.0, 0.3])
    pts = np.array([a, a + [0.05, 0, 0], a + [0.1, 0.02, 0], a + [0, 0.4, 0], a + [0.04, 0.4, 0], a + [0, -0.4, 0.2]])
    cl = fruit_clusters(pts, link_m=0.08)
    assert len(cl) == 3  # the chain a..a+0.1 links through its middle point
    assert np.allclose(cl[0], pts[:3].mean(axis=0)) and np.allclose(cl[1], pts[3:5].mean(axis=0))
    assert fruit_clusters(np.zeros((0, 3))) == []


def test_nbv_aims_poses_at_the_fruit_seen_and_forgets_them_on_a_new_look():
    robot = DepthRobot(sphere_fruits())
    src = make_viewpoint_source("nbv", PLANT, robot, max_views=6)
    n_fixed = len(src.candidates)
    look = observe_source(robot, FakePerception(robot), src)
    assert len(look.captures) == 6
    fruit = [c for c, _, _ in sphere_fruits().values()]
    # three fruit more than 0.1 m apart: three clusters, each aimed at where its fruit is
    assert len(src.targets) == 3
    assert all(min(np.linalg.norm(t - f) for f in fruit) < 1e-6 for t in src.targets)
    aimed = [c for c in src.candidates if c.name.startswith("nbvt")]
    assert len(src.candidates) == n_fixed + len(aimed) and aimed
    assert all(min(np.linalg.norm(c.target_base_m - t) for t in src.targets) < 1e-9 for c in aimed)
    src.start()
    assert src.targets == [] and len(src.candidates) == n_fixed
    off = make_viewpoint_source("nbv", PLANT, robot, max_views=6, fruit_targets=False)
    observe_source(robot, FakePerception(robot), off)
    assert off.targets == [] and not any(c.name.startswith("nbvt") for c in off.candidates)


def test_a_look_maps_only_the_plant_it_looks_at():
    # a neighbour's fruit 0.8 m to the side is seen (the fake perception sees every fruit) but not mapped
    fruits = {**sphere_fruits(), 9: (PLANT + [0.0, 0.8, 0.0], 0.03, "ripe")}
    robot = FakeRobot(fruits)
    for kind in ("quarter-sphere", "nbv"):
        look = observe_source(robot, FakePerception(robot), make_viewpoint_source(kind, PLANT, robot, max_views=5))
        centres = [f.center_base_m for f in look.semantic_map.fruits()]
        assert len(centres) == 3, kind
        assert all(np.linalg.norm(c - fruits[9][0]) > 0.3 for c in centres)


def test_reach_answers_are_kept_by_pose_not_by_name():
    # the aimed poses' names (nbvt0_...) come back in the next look around another cluster
    calls = []
    reach = lambda T: calls.append(T[:3, 3].copy()) or T[1, 3] > 0  # noqa: E731
    a = candidate_viewpoints(PLANT, radii=(0.3,), azimuths_deg=(40.0,), elevations_deg=(0.0,), prefix="nbvt0")[0]
    b = candidate_viewpoints(PLANT + [0.0, -0.4, 0.0], radii=(0.3,), azimuths_deg=(40.0,), elevations_deg=(0.0,), prefix="nbvt0")[0]
    assert a.name == b.name
    src = RandomViewpoints(quarter_sphere_viewpoints(PLANT), [a], reach, max_views=5)
    assert src.reachable(a) and not src.reachable(b) and src.reachable(a)
    assert len(calls) == 2


def test_a_look_takes_the_map_settings_it_is_given_and_keeps_the_plants_region():
    from p2ag.mapping.semantic_map import MapConfig

    robot = FakeRobot(sphere_fruits())
    src = make_viewpoint_source("quarter-sphere", PLANT)
    default = observe_source(robot, FakePerception(robot), src).semantic_map.config
    look = observe_source(robot, FakePerception(robot), src, map_config=MapConfig(radius_prior="outline"))
    assert default.radius_prior == "width" and look.semantic_map.config.radius_prior == "outline"
    assert look.semantic_map.config.roi_center_m == default.roi_center_m is not None
