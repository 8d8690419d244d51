"""Bad input to the map/decision/harvest commands: one line naming the fault, exit 2, no output."""

from __future__ import annotations


def test_eval_harvest_rejects_bad_depth(run_cli, tmp_path):
    out = tmp_path / "r.json"
    res = run_cli("eval", "harvest", "--plants", "1", "--depth", "sonar", "--out", out)
    assert res.returncode == 2 and "--depth" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_eval_harvest_rejects_a_corrupt_pick_model(run_cli, tmp_path):
    bad = tmp_path / "pick.json"
    bad.write_text('{"format": "something else"}')
    out = tmp_path / "r.json"
    res = run_cli("eval", "harvest", "--plants", "1", "--pick-model", bad, "--out", out)
    assert res.returncode == 2 and "pick.json" in res.stderr and "not a pick model" in res.stderr
    assert not out.exists()


def test_train_pick_rejects_too_few_plants(run_cli, tmp_path):
    res = run_cli("train", "pick", "--plants", "2", "--out", tmp_path / "m")
    assert res.returncode == 2 and "--plants" in res.stderr
    assert not (tmp_path / "m").exists()


def test_train_pick_rejects_an_unknown_or_repeated_perception(run_cli, tmp_path):
    for bad in ("pipeline,oracle", "gt,gt", ","):
        res = run_cli("train", "pick", "--plants", "4", "--perception", bad, "--out", tmp_path / "m")
        assert res.returncode == 2 and "--perception" in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "m").exists()


def test_train_pick_rejects_an_unknown_or_repeated_foliage_level(run_cli, tmp_path):
    for bad in ("normal,lush", "dense,dense", ","):
        res = run_cli("train", "pick", "--plants", "4", "--foliage", bad, "--out", tmp_path / "m")
        assert res.returncode == 2 and "--foliage" in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "m").exists()
