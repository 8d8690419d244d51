"""``p2ag batch --engine local``: statuses, exit codes, totals, the same files as ``p2ag run``, resume."""

from __future__ import annotations

import csv
import json
import os
import shutil

import pytest

from p2ag import LABELS

from .conftest import COMMON, frame_files, frame_jsons, p2ag, read_summary


@pytest.fixture(scope="module")
def first_batch(batch_inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "out"
    paths = [batch_inputs[k] for k in ("row0", "row1", "row2", "bad")]
    res = p2ag("batch", "--inputs", *paths, "--out", out, "--workers", "2", *COMMON)
    return out, paths, res


def test_statuses_exit_code_and_error_line(first_batch, batch_inputs, tmp_path, run_cli):
    out, paths, res = first_batch
    assert res.returncode == 1, res.stderr
    summary = read_summary(out)
    assert summary["engine"] == "local" and summary["workers"] == 2
    status = {r["name"]: r["status"] for r in summary["inputs"]}
    assert status == {"row0": "ok", "row1": "ok", "row2": "ok", "bad": "error"}
    assert [r["input"] for r in summary["inputs"]] == [str(p) for p in paths]
    # the error is the one line `p2ag run` prints for that folder, and the bad input wrote nothing
    run = run_cli("run", "--frames", batch_inputs["bad"], "--out", tmp_path / "run_bad", *COMMON)
    assert run.returncode == 2
    bad = next(r for r in summary["inputs"] if r["name"] == "bad")
    assert bad["error"] == run.stderr.strip().splitlines()[-1]
    assert "cannot be read as an image" in bad["error"]
    assert bad["error"] in res.stderr.replace("\n", " ") or bad["error"] in res.stderr
    assert not (out / "bad").exists()


def test_per_frame_files_are_those_of_p2ag_run(first_batch, batch_inputs, tmp_path, run_cli):
    out, _, _ = first_batch
    run = run_cli("run", "--frames", batch_inputs["row1"], "--out", tmp_path / "run1", *COMMON)
    assert run.returncode == 0, run.stderr
    mine, theirs = frame_files(out / "row1"), frame_files(tmp_path / "run1")
    assert len(mine) == 4 and mine == theirs


def test_totals_equal_the_per_frame_files(first_batch):
    out, _, _ = first_batch
    summary = read_summary(out)
    grand = {lab: 0 for lab in LABELS}
    n_frames = n_fruit = 0
    for r in summary["inputs"]:
        if r["status"] != "ok":
            continue
        counts = {lab: 0 for lab in LABELS}
        files = frame_jsons(out / r["name"])
        fruits = [f for p in files for f in json.loads(p.read_text())["fruits"]]
        for f in fruits:
            counts[f["label"]] += 1
        assert r["frames"] == len(files) == 4
        assert r["fruits"] == len(fruits) > 0
        assert r["by_label"] == counts
        # frames carry T_base_cam: the map fuses four views of one plant into fewer unique fruits
        assert 0 < r["unique_fruits"] <= r["fruits"]
        assert sum(r["unique_by_label"].values()) == r["unique_fruits"]
        n_frames += len(files)
        n_fruit += len(fruits)
        grand = {lab: grand[lab] + counts[lab] for lab in LABELS}
    t = summary["totals"]
    assert (t["inputs"], t["ok"], t["error"], t["skipped"]) == (4, 3, 1, 0)
    assert (t["frames"], t["fruits"], t["by_label"]) == (n_frames, n_fruit, grand)
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [row["name"] for row in rows] == ["row0", "row1", "row2", "bad"]
    assert sum(int(row["fruits"]) for row in rows) == n_fruit
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rerun_skips_finished_inputs_and_force_redoes_them(batch_inputs, tmp_path, batch):
    out = tmp_path / "out"
    rows = [batch_inputs[k] for k in ("row0", "row2")]
    first = batch("--inputs", *rows, "--out", out, "--workers", "1", *COMMON)
    assert first.returncode == 0, first.stderr
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/*.json")}
    totals = read_summary(out)["totals"]

    again = batch("--inputs", *rows, "--out", out, "--workers", "1", *COMMON)
    assert again.returncode == 0, again.stderr
    assert "skipped" in again.stderr
    summary = read_summary(out)
    assert [r["status"] for r in summary["inputs"]] == ["skipped", "skipped"]
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*.json")} == before
    assert {k: summary["totals"][k] for k in ("frames", "fruits", "by_label", "unique_fruits")} == \
        {k: totals[k] for k in ("frames", "fruits", "by_label", "unique_fruits")}

    forced = batch("--inputs", *rows, "--out", out, "--workers", "1", "--force", *COMMON)
    assert forced.returncode == 0, forced.stderr
    assert [r["status"] for r in read_summary(out)["inputs"]] == ["ok", "ok"]
    assert all(p.stat().st_mtime_ns != t for p, t in before.items())

    # other settings are other results: not skipped
    other = batch("--inputs", *rows, "--out", out, "--workers", "1", "--segmenter", "classical")
    assert other.returncode == 0, other.stderr
    assert [r["status"] for r in read_summary(out)["inputs"]] == ["ok", "ok"]
    assert len(list((out / "row0").glob("*_overlay.png"))) == 4


def test_changed_input_is_redone(batch_inputs, tmp_path, batch):
    src = tmp_path / "row"
    shutil.copytree(batch_inputs["row1"], src)
    out = tmp_path / "out"
    assert batch("--inputs", src, "--out", out, "--workers", "1", *COMMON).returncode == 0
    victim = sorted((src / "rgb").iterdir())[0]
    os.utime(victim, ns=(victim.stat().st_atime_ns, victim.stat().st_mtime_ns + 10**9))
    (src / "rgb" / sorted(p.name for p in (src / "rgb").iterdir())[-1]).unlink()  # one frame fewer
    res = batch("--inputs", src, "--out", out, "--workers", "1", *COMMON)
    assert res.returncode == 0, res.stderr
    r = read_summary(out)["inputs"][0]
    assert r["status"] == "ok" and r["frames"] == 3
    assert len(frame_jsons(out / "row")) == 3  # the removed frame's old result is gone


def test_names_clash_and_glob(batch_inputs, tmp_path, batch):
    a, b = tmp_path / "a" / "row0", tmp_path / "b" / "row0"
    shutil.copytree(batch_inputs["row0"], a)
    shutil.copytree(batch_inputs["row0"], b)
    out = tmp_path / "out"
    res = batch("--inputs", str(tmp_path / "*" / "row0"), "--out", out, "--workers", "1", *COMMON)
    assert res.returncode == 0, res.stderr
    summary = read_summary(out)
    assert [r["name"] for r in summary["inputs"]] == ["row0", "row0_2"]
    assert frame_files(out / "row0") == frame_files(out / "row0_2")


def test_bad_options_are_one_line_and_exit_2(batch_inputs, tmp_path, batch):
    res = batch("--inputs", batch_inputs["row0"], "--out", tmp_path / "o", "--workers", "0")
    assert res.returncode == 2 and res.stderr.strip().startswith("p2ag: error:") and "--workers" in res.stderr
    res = batch("--inputs", batch_inputs["row0"], "--out", tmp_path / "o", "--engine", "spark")
    assert res.returncode == 2 and "--engine" in res.stderr
    assert not (tmp_path / "o").exists()


def test_a_bag_input_gives_the_same_frames_as_p2ag_run_bag(tmp_path, batch):
    from p2ag.cli import main
    from p2ag.sim.dataset import write_dataset_bag

    bag = tmp_path / "row_bag"
    write_dataset_bag(bag, plants=1, seed=21, views_per_plant=2, width=160, height=120, progress=False)
    out = tmp_path / "out"
    res = batch("--inputs", bag, "--out", out, "--segmenter", "classical")
    assert res.returncode == 0, res.stderr
    row = read_summary(out)["inputs"][0]
    assert row["status"] == "ok" and row["frames"] == 2 and row["name"] == "row_bag"
    main(["run", "--bag", str(bag), "--out", str(tmp_path / "run"), "--segmenter", "classical"])
    assert frame_files(out / "row_bag") == frame_files(tmp_path / "run")  # byte-identical per-frame files, stamps and frame ids included
