"""``p2ag plan`` end to end on a small simulated folder of four recorded views."""

from __future__ import annotations

import json


import numpy as np  # noqa: E402
import pytest  # noqa: E402

from p2ag.cli import main  # noqa: E402
from p2ag.harvest.replay import ReplayRobot  # noqa: E402
from p2ag.models import shipped_path  # noqa: E402
from p2ag.sim.config import sim_grasp_config  # noqa: E402


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    pytest.importorskip("mujoco")
    from p2ag.sim.dataset import write_dataset

    out = tmp_path_factory.mktemp("plan") / "plant0"
    # a plant with ripe reachable fruit (asserted below); since fruit ripen (p2ag.sim.ripening) seed 0's plant has none
    write_dataset(out, plants=1, seed=8, progress=False)
    return out


def run(argv):
    """p2ag's exit status for ``argv`` (0 when main returns)."""
    try:
        main(argv)
    except SystemExit as e:
        return e.code
    return 0


def test_plan_maps_the_plant_and_picks_a_ripe_fruit(recorded, tmp_path, capsys):
    out = tmp_path / "out"
    # simulated views: the classifier calibrated for the simulated camera, as for every simulated frame (README);
    # the real-photo default calls few simulated ripe fruit ripe (benchmarks/bench_led.py --sim)
    simcam = str(shipped_path("ripeness_simcam_lr.npz"))
    assert run(["plan", "--frames", str(recorded), "--out", str(out), "--classifier", simcam]) == 0
    names = ["p000_centre", "p000_left", "p000_right", "p000_top"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{n}.json" for n in names] + [f"{n}_overlay.png" for n in names] + ["figure5.png", "map.json", "map.png", "plan.json", "run.json"])
    truth = json.loads((recorded / "ground_truth.json").read_text())["fruits"]
    centres = np.array([f["center_base_m"] for f in truth])
    fruits = json.loads((out / "map.json").read_text())["fruits"]
    assert fruits
    errs = []
    for f in fruits:
        d = np.linalg.norm(centres - np.asarray(f["center_base_m"]), axis=1)
        if d.min() < 0.03:
            errs.append(d.min())
    assert len(errs) >= 0.7 * len(fruits) and np.median(errs) < 0.006  # fused centres a few mm from the truth
    plan = json.loads((out / "plan.json").read_text())
    assert plan["pick"] is True and plan["views"] == names
    target = next(f for f in fruits if f["id"] == plan["fruit_id"])
    nearest = truth[int(np.argmin(np.linalg.norm(centres - np.asarray(target["center_base_m"]), axis=1)))]
    assert nearest["class"] == "ripe"
    assert "pick fruit" in capsys.readouterr().err


def test_plan_views_option_picks_and_orders_frames(recorded, tmp_path):
    robot = ReplayRobot.from_folder(recorded, ["p000_top", "p000_left"])
    assert robot.view_names == ("p000_top", "p000_left")
    assert robot.grasp_config.reach_max_m == sim_grasp_config().reach_max_m  # the arm block of camera.json
    assert robot.execute(None).status == "refused"
    out = tmp_path / "two"
    assert run(["plan", "--frames", str(recorded), "--out", str(out), "--views", "p000_left,p000_top", "--segmenter", "classical"]) == 0
    assert json.loads((out / "plan.json").read_text())["views"] == ["p000_left", "p000_top"]
    assert not (out / "p000_centre.json").exists()


def test_plan_without_poses_or_with_unknown_views_fails_in_one_line_and_writes_nothing(recorded, tmp_path, capsys):
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(recorded, bare)
    cam = json.loads((bare / "camera.json").read_text())
    cam.pop("frames")
    (bare / "camera.json").write_text(json.dumps(cam))
    out = tmp_path / "out"
    assert run(["plan", "--frames", str(bare), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "camera.json" in err[0] and "T_base_cam" in err[0]
    assert not out.exists()
    assert run(["plan", "--frames", str(recorded), "--out", str(out), "--views", "p000_left,nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]
    assert not out.exists()


def test_plan_from_a_bag_maps_the_same_fruit_as_from_the_folder_and_records_rerun(tmp_path):
    from p2ag.sim.dataset import write_dataset_bag

    folder, bag = tmp_path / "frames", tmp_path / "plant_bag"
    write_dataset_bag(bag, plants=1, seed=0, out=folder, width=320, height=240, progress=False)
    a, b = tmp_path / "from_folder", tmp_path / "from_bag"
    assert run(["plan", "--frames", str(folder), "--out", str(a), "--segmenter", "classical"]) == 0
    rrd = tmp_path / "cycle.rrd"
    assert run(["plan", "--bag", str(bag), "--out", str(b), "--segmenter", "classical", "--rerun", str(rrd)]) == 0
    ja, jb = (json.loads((d / "map.json").read_text()) for d in (a, b))
    ma, mb = ja["fruits"], jb["fruits"]
    # the classical segmenter finds few of these fruit; what it finds 2-4 m away (the greenhouse behind)
    # lies outside the camera's working range and is left out the same way from both sources
    assert ja["n_observations"] == jb["n_observations"] > 0 and len(ma) == len(mb)
    assert [u["not_mapped"] for u in ja["unplaced"]] == [u["not_mapped"] for u in jb["unplaced"]]
    assert ja["unplaced"] and all(u["not_mapped"] for u in ja["unplaced"])
    ca = np.array(sorted(f["center_base_m"] for f in ma)).reshape(-1, 3)
    cb = np.array(sorted(f["center_base_m"] for f in mb)).reshape(-1, 3)
    np.testing.assert_allclose(ca, cb, atol=1e-3)  # the bag's TF gives the same camera poses
    assert json.loads((b / "plan.json").read_text())["views"] == ["000000", "000001", "000002", "000003"]
    data = rrd.read_bytes()
    assert rrd.stat().st_size > 1000 and b"world/views/000000" in data and b"world/map/fruits" in data
    assert not list(tmp_path.glob(".*.tmp-*"))


def test_plan_needs_exactly_one_input(tmp_path, recorded, capsys):
    assert run(["plan", "--out", str(tmp_path / "o")]) == 2
    assert run(["plan", "--frames", str(recorded), "--bag", str(recorded), "--out", str(tmp_path / "o")]) == 2
    assert run(["plan", "--frames", str(recorded), "--rgb-topic", "/x", "--out", str(tmp_path / "o")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 3 and not (tmp_path / "o").exists()


def test_plan_writes_through_the_one_writer_and_a_failure_leaves_nothing(recorded, tmp_path, monkeypatch):
    import p2ag.commands.plan as plan_mod

    out = tmp_path / "out"
    assert run(["plan", "--frames", str(recorded), "--out", str(out), "--segmenter", "classical"]) == 0
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "complete" and manifest["frames"] == 4 and manifest["input"] == str(recorded)

    def broken(*args, **kwargs):
        real(*args, **kwargs)  # the cycle's files are written, then something fails
        raise OSError(28, "No space left on device", str(args[0]))

    real = plan_mod.write_cycle_outputs
    monkeypatch.setattr(plan_mod, "write_cycle_outputs", broken)
    failed = tmp_path / "failed"
    assert run(["plan", "--frames", str(recorded), "--out", str(failed), "--segmenter", "classical"]) == 2
    assert not failed.exists()  # the views' files and the cycle's files are rolled back with the folder
def test_plan_viewpoints_choose_among_the_recorded_views(recorded, tmp_path, capsys):
    out = tmp_path / "nbv"
    assert run(["plan", "--frames", str(recorded), "--out", str(out), "--viewpoints", "nbv", "--max-views", "3",
                "--segmenter", "classical"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["viewpoints"] == "nbv" and len(plan["views"]) <= 3 and plan["views"][0] == "p000_centre"
    assert len(set(plan["views"])) == len(plan["views"])
    capsys.readouterr()
    assert run(["plan", "--frames", str(recorded), "--out", str(tmp_path / "s8"), "--viewpoints", "sphere8"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sphere8" in err[0] and not (tmp_path / "s8").exists()
