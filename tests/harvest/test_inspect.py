"""Targeted looks at the fruit the map is unsure of, and the confirming look's second close-up from a
clear pose, with the pure-Python robot of test_loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from p2ag import LABELS
from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import PickGate
from p2ag.harvest.confirm import ConfirmingLook
from p2ag.harvest.inspect import TargetedLook
from p2ag.harvest.loop import HarvestLoop
from p2ag.harvest.policy import MapPolicy
from p2ag.harvest.viewpoints import camera_reach
from p2ag.mapping.occupancy import GridBox, OccupancyGrid
from p2ag.mapping.viewpoints import look_from, quarter_sphere_viewpoints
from p2ag.types import Fruit

from .test_confirm import DepthRobot
from .test_loop import PLANT, FakePerception, always_pick_ripe, sphere_fruits


class HiddenPerception(FakePerception):
    """Every fruit as the fake perception sees it (surface point, depth over the whole mask), except
    fruit 1, which shows only in the centre view with an unsure detection (score 0.5), unless the view
    is a targeted look (``insp...``); in a close-up (``confirm``) whose depth is all near (a leaf in
    front of the camera) no fruit shows."""

    def process(self, frame, view=None):
        res = super().process(frame, view)
        eye = np.asarray(frame.T_base_cam)[:3, 3]
        keep = []
        for fid, o in zip(sorted(self.robot.fruits), res.observations):
            c, r, _ = self.robot.fruits[fid]
            o.xyz_base_m = np.asarray(c, float) - r * (c - eye) / np.linalg.norm(c - eye)
            o.valid_depth_px = int(o.area_px)
            if view == "confirm" and frame.depth_m is not None and float(np.nanmax(frame.depth_m)) < 0.1:
                continue
            if fid == 1 and not (view or "").startswith(("insp", "confirm", "clear")):
                if view != "centre":
                    continue
                o.score = 0.5
            keep.append(o)
        res.observations = keep
        return res


class LeafAtRobot(DepthRobot):
    """Far background everywhere, except from the poses in ``blocked`` (a leaf 5 cm in front)."""

    def __init__(self, fruits):
        super().__init__(fruits, near_m=None)
        self.blocked: list[np.ndarray] = []

    def capture(self):
        f = super().capture()
        if any(np.allclose(self.T, B) for B in self.blocked):
            f.depth_m[:] = 0.05
        return f


def make(robot, inspect=True, confirm=None):
    planner = GraspPlanner(robot.grasp_config)
    perception = HiddenPerception(robot)
    model = always_pick_ripe()
    targeted = TargetedLook(model.gate, planner, reach=camera_reach(robot), step_px=1) if inspect else None
    loop = HarvestLoop(robot, perception, MapPolicy(model, planner), quarter_sphere_viewpoints(PLANT, radius=0.4),
                       max_cycles=6, inspect=targeted, confirm=confirm)
    return loop, perception


def test_a_fruit_seen_once_unsure_is_looked_at_again_and_picked():
    robot = LeafAtRobot(sphere_fruits())
    loop, _ = make(robot, inspect=False)
    look = loop.look()
    f1 = min(look.semantic_map.fruits(), key=lambda f: np.linalg.norm(f.center_base_m - robot.fruits[1][0]))
    assert f1.n_views == 1 and PickGate().reason(f1) == "too_little_support"
    loop.run()
    assert robot.executed == [2]  # without a targeted look the gate stops fruit 1
    robot = LeafAtRobot(sphere_fruits())
    loop, _ = make(robot)
    look = loop.look()
    assert [i.why for i in look.inspections] == ["too_little_support"]
    ins = look.inspections[0]
    assert ins.view.startswith("insp0_") and ins.reached and ins.clear > 0.9 and ins.capture is not None
    assert len(look.captures) == 4  # the source's views are counted apart from the targeted look
    f1 = min(look.semantic_map.fruits(), key=lambda f: np.linalg.norm(f.center_base_m - robot.fruits[1][0]))
    assert f1.n_views == 2 and PickGate().reason(f1) is None
    assert ins.helped and ins.to_json()["why"] == "too_little_support"
    loop.run()
    assert sorted(robot.executed) == [1, 2]


def fruit(fid, label, p_ripe, score=1.0, center=None, radius=0.03, views=2):
    probs = {k: 0.0 for k in LABELS}
    probs[label] = 1.0 - p_ripe if label != "ripe" else p_ripe
    probs["ripe"] = p_ripe
    per_view = {f"v{k}": {"area_px": 500.0, "valid_depth_px": 500, "valid_depth_frac": 1.0, "score": score, "depth_m": 0.4,
                          "visibility": 0.8, "label": label, "fit": "fit"} for k in range(views)}
    return Fruit(fid, np.asarray(PLANT if center is None else center, float), radius, label, probs, per_view=per_view)


def test_which_fruit_get_a_targeted_look():
    planner = GraspPlanner(DepthRobot(sphere_fruits()).grasp_config)
    t = TargetedLook(PickGate(), planner, min_p_ripe=0.25, max_per_look=3)
    fruits = [fruit(1, "ripe", 0.95),  # passes the gate: no look
              fruit(2, "ripe", 0.9, score=0.5, views=1, center=PLANT + [0, 0.1, 0]),  # one unsure view: too_little_support
              fruit(3, "half_ripe", 0.3, center=PLANT + [0, -0.1, 0]),  # unsure label
              fruit(4, "half_ripe", 0.2, center=PLANT + [0, 0, 0.1]),  # under min_p_ripe: no look
              fruit(5, "ripe", 0.55, center=PLANT + [0, 0, -0.1]),  # under the gate's fused 0.60: below_ripeness_gate
              fruit(6, "ripe", 0.9, radius=0.008, center=PLANT + [0, 0.1, 0.1]),  # too small: not_graspable
              fruit(7, "ripe", 0.9, score=0.5, views=1, center=PLANT + [2.0, 0, 0])]  # out of the arm's reach
    got = t.wanted(fruits)
    assert [(f.id, why) for f, why in got] == [(2, "too_little_support"), (6, "not_graspable"), (5, "below_ripeness_gate")]
    assert [f.id for f, _ in TargetedLook(PickGate(), planner, max_per_look=5).wanted(fruits)] == [2, 6, 5, 3]
    # a place where a targeted look did not help once (max_per_fruit) is not looked at again
    t.futile.append(np.asarray(PLANT + [0, 0.1, 0.005]))
    assert [f.id for f, _ in t.wanted(fruits)] == [6, 5, 3]


def free_grid():
    """A grid of free space around the plant's fruit centre: (centre, radius, grid, voxel centres)."""
    c = np.asarray(PLANT, float)
    box = GridBox.around(c, np.array([0.4, 0.4, 0.4]), 0.02)
    grid = OccupancyGrid(box)
    grid.log_odds[:] = -1.0
    return c, 0.03, grid, box.centers().reshape(-1, 3)


def test_the_targeted_pose_sees_the_fruit_past_the_leaf():
    c, r, grid, P = free_grid()
    # a leaf on the robot's side (-x) of the fruit, over its left half (+y) and the middle
    grid.log_odds[(np.abs(P[:, 0] - (c[0] - 0.1)) < 0.011) & (P[:, 1] > c[1] - 0.06) & (np.abs(P[:, 2] - c[2]) < 0.2)] = 2.0
    t = TargetedLook(PickGate(), GraspPlanner(DepthRobot(sphere_fruits()).grasp_config), elevations_deg=(0.0,),
                     azimuths_deg=(-60.0, 0.0, 60.0), radii=(0.25,))
    vp, clear = t.best_pose(grid, c, r, "insp0")
    assert vp.name == "insp0_r25_a-60_e+0" and clear == 1.0  # from the robot's right (-y), past the leaf's edge
    assert vp.eye_base_m[1] < c[1]
    refused = TargetedLook(PickGate(), t.planner, reach=lambda T: False, elevations_deg=(0.0,), azimuths_deg=(-60.0, 0.0, 60.0),
                           radii=(0.25,))
    assert refused.best_pose(grid, c, r, "insp0")[0] is None
    grid.log_odds[(np.abs(P[:, 0] - (c[0] - 0.1)) < 0.011)] = 2.0  # a wall: no pose sees it
    vp, clear = t.best_pose(grid, c, r, "insp0")
    assert vp is None and clear == 0.0


def test_a_ripe_fruit_whose_shoulders_no_view_saw_is_looked_at_from_above():
    c, r, grid, _ = free_grid()
    planner = GraspPlanner(DepthRobot(sphere_fruits()).grasp_config)
    gate = PickGate(require_shoulders_seen=1.0)
    t = TargetedLook(gate, planner, radii=(0.25,))
    f = fruit(1, "ripe", 0.95)
    f.surface_shoulders_seen = False
    assert t.why(f) == "below_ripeness_gate" and t.needs_shoulders(f)
    vp, _ = t.best_pose(grid, c, r, "insp0", from_above=t.needs_shoulders(f))
    assert vp.eye_base_m[2] > c[2] + 0.25 * np.sin(np.radians(14.0))  # from 15 degrees up or more
    assert not TargetedLook(PickGate(require_shoulders_seen=0.0), planner).needs_shoulders(f)  # the gate does not ask
    f.surface_shoulders_seen = True
    assert t.why(f) is None and not t.needs_shoulders(f)


def test_a_blocked_close_up_is_taken_again_from_a_clear_pose():
    robot = LeafAtRobot(sphere_fruits())
    strict = ConfirmingLook(HiddenPerception(robot), min_map_views=99)  # the map's views alone never suffice
    loop, perception = make(robot, inspect=True, confirm=strict)
    strict.perception = perception
    look = loop.look()
    choice, _ = loop.decide(look)
    robot.blocked = [strict.camera_pose(choice.plan)]
    target = next(f for f in look.semantic_map.fruits() if f.id == choice.plan.fruit_id)
    first = strict.check(robot, choice.plan, target)
    assert not first.ok and first.blocked_share == 1.0 and not first.second_look
    c = np.asarray(choice.plan.grasp_center_base_m, float)
    clear = strict.check(robot, choice.plan, target, second_pose=lambda p, r: look_from(p + np.array([-0.25, 0.1, 0.0]), p))
    assert clear.ok and clear.second_look and "from a clear pose: confirmed" in clear.reason
    assert clear.to_json()["second_look"] is True
    assert not strict.check(robot, choice.plan, target, second_pose=lambda p, r: None).ok
    # the loop hands the confirming look the targeted look's clearest pose
    after, dropped, conf = loop.confirmed(look, choice, [])
    assert conf.ok and conf.second_look and not dropped and after.plan.pick
    assert np.linalg.norm(np.asarray(after.plan.grasp_center_base_m) - c) < 0.016


def test_the_silhouette_radius_is_the_largest_mask_as_a_disc_and_the_fingers_open_to_it():
    from p2ag.harvest.inspect import silhouette_radius
    from p2ag.mapping.semantic_map import SemanticMap
    from p2ag.types import FruitObservation

    cam = DepthRobot(sphere_fruits()).capture().camera
    c = np.asarray(PLANT, float)
    smap = SemanticMap()
    obs = []
    for k, (name, dist, area) in enumerate((("a", 0.4, 100.0), ("b", 0.2, 300.0))):
        T = look_from(c + np.array([-dist, 0.0, 0.0]), c)
        o = FruitObservation(id=k, view=name, bbox_xyxy=np.zeros(4, np.float32), score=1.0, area_px=area,
                             centroid_px=np.zeros(2), depth_m=dist - 0.03, depth_source="centroid", xyz_camera_m=np.zeros(3),
                             xyz_base_m=c, width_m=0.06, label="ripe", label_probs={k2: float(k2 == "ripe") for k2 in LABELS})
        smap.add(name, [], T_base_cam=T, camera=cam)
        obs.append(o)
    f = Fruit(1, c, 0.02, "ripe", {"ripe": 1.0}, observations=obs)
    # view a: sqrt(100 / pi) px at 0.4 m with fx = fy = 100; view b: sqrt(300 / pi) px at 0.2 m
    want = max(np.sqrt(100 / np.pi) * 0.4 / 100.0, np.sqrt(300 / np.pi) * 0.2 / 100.0)
    assert abs(silhouette_radius(f, smap) - want) < 1e-9
    assert silhouette_radius(Fruit(2, c, 0.02, "ripe", {}, observations=[obs[0]]), SemanticMap()) is None  # no view known

    # in the loop: a fruit whose map radius is half its true one gets the fingers opened to its masks
    robot = LeafAtRobot(sphere_fruits())
    loop, _ = make(robot, confirm=None)
    look = loop.look()
    choice, _ = loop.decide(look)
    target = next(f for f in look.semantic_map.fruits() if f.id == choice.plan.fruit_id)
    r_sil = silhouette_radius(target, look.semantic_map)
    small = replace(choice.plan, target_radius_m=r_sil - 0.01)
    assert loop.widened(look, small).target_radius_m == r_sil
    assert loop.widened(look, replace(small, target_radius_m=r_sil - 0.002)).target_radius_m == r_sil - 0.002  # under 3 mm: kept
    loop.inspect.widen_to_silhouette = False
    assert loop.widened(look, small).target_radius_m == r_sil - 0.01


def test_the_confirming_look_moves_to_the_clearest_pose_only_when_it_sees_much_more():
    c, r, grid, P = free_grid()
    t = TargetedLook(PickGate(), GraspPlanner(DepthRobot(sphere_fruits()).grasp_config), elevations_deg=(0.0,),
                     azimuths_deg=(-60.0, 0.0, 60.0), radii=(0.25,))
    behind = look_from(c + np.array([-0.3, 0.0, 0.0]), c)  # the pose behind the pre-grasp pose, along -x
    assert t.clearer_pose(grid, c, r, behind) is behind  # nothing in the way: it stays
    leaf = (np.abs(P[:, 0] - (c[0] - 0.1)) < 0.011) & (np.abs(P[:, 1] - c[1]) < 0.05) & (np.abs(P[:, 2] - c[2]) < 0.05)
    grid.log_odds[leaf] = 2.0  # a leaf 10 cm in front of the fruit on that line
    moved = t.clearer_pose(grid, c, r, behind)
    assert moved is not behind and abs(moved[1, 3] - c[1]) > 0.15  # from the side, past the leaf
    assert t.clearer_pose(grid, c, r, behind, in_limits=lambda T: False) is behind  # no pose the arm reaches: it stays


def _eval_harvest_options(monkeypatch, tmp_path, flags: list[list[str]]) -> list[dict]:
    """The keyword options that `p2ag eval harvest FLAGS` hands run_eval_harvest, once per flag list."""
    from typer.testing import CliRunner

    import p2ag.commands.evaluate as evaluate
    from p2ag.cli import app

    seen = []

    def fake(out, plants, seed, mode, perception, pick_model, baseline, **kw):
        seen.append(kw)
        return {"plants": plants, "ripe_reachable": 0, "harvest": {"picked_ripe_reachable": 0, "successes": 0, "attempts": 0}}

    monkeypatch.setattr(evaluate, "run_eval_harvest", fake)
    runner = CliRunner()
    for flag in flags:
        res = runner.invoke(app, ["eval", "harvest", "--plants", "1", "--out", str(tmp_path / "r.json"), *flag])
        assert res.exit_code == 0, res.output
    return seen


def test_eval_harvest_passes_targeted_looks_through(monkeypatch, tmp_path):
    got = _eval_harvest_options(monkeypatch, tmp_path, [[], ["--no-targeted-looks"], ["--targeted-looks"]])
    assert [kw["targeted_looks"] for kw in got] == [True, False, True]


def test_the_trial_takes_the_targeted_looks_counts_from_its_config(monkeypatch):
    import pytest

    import p2ag.evaluation.trial as trial
    from p2ag.decision.pick import default_pick_model
    from p2ag.sim.config import HarvestConfig

    made = []

    class Spy(TargetedLook):
        def __init__(self, *a, **kw):
            made.append(kw)
            super().__init__(*a, **kw)

    class Stop(Exception):
        pass

    def no_loop(*a, **kw):
        raise Stop

    monkeypatch.setattr(trial, "TargetedLook", Spy)
    monkeypatch.setattr(trial, "HarvestLoop", no_loop)
    for per_look, per_fruit in ((3, 1), (5, 2)):
        with pytest.raises(Stop):
            trial.run_trial(0, default_pick_model(), "gt", HarvestConfig(targeted_max_per_look=per_look,
                                                                         targeted_max_per_fruit=per_fruit))
        assert (made[-1]["max_per_look"], made[-1]["max_per_fruit"]) == (per_look, per_fruit)
    assert HarvestConfig().targeted_max_per_look == TargetedLook.max_per_look == 3
    assert HarvestConfig().targeted_max_per_fruit == TargetedLook.max_per_fruit == 1


def test_eval_harvest_passes_the_segmenter_model_through(monkeypatch, tmp_path):
    from pathlib import Path

    got = _eval_harvest_options(monkeypatch, tmp_path, [[], ["--model", str(tmp_path / "m.onnx")]])
    assert [kw["model_path"] for kw in got] == [None, Path(tmp_path / "m.onnx")]


def test_eval_harvest_refuses_a_bad_segmenter_model_before_any_work(tmp_path):
    import pytest

    from p2ag.commands.evaluate import run_eval_harvest
    from p2ag.errors import InputError

    bad = tmp_path / "m.onnx"
    bad.write_bytes(b"not a model")
    out = tmp_path / "r.json"
    with pytest.raises(InputError):
        run_eval_harvest(out, 1, 0, "ideal", "pipeline", baseline=False, model_path=bad)
    with pytest.raises(InputError, match="--perception pipeline"):
        run_eval_harvest(out, 1, 0, "ideal", "gt", baseline=False, model_path=bad)
    assert not out.exists()


def test_the_simulated_robot_pipeline_takes_another_segmenter_model():
    import pytest

    from p2ag.sim.config import sim_pipeline
    from p2ag.segmentation.yolact.runtime import DEFAULT_MODEL

    effl0 = DEFAULT_MODEL.parent / "yolact_effl0.onnx"
    if not effl0.is_file():
        pytest.skip("no shipped EfficientNet-Lite0 model")
    pipe = sim_pipeline(threads=1, model_path=effl0)
    assert pipe.segmenter.meta["config"]["backbone"] == "efficientnet-lite0"
    assert sim_pipeline(threads=1).segmenter.meta["config"]["backbone"] != "efficientnet-lite0"
