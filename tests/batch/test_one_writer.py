"""``p2ag batch`` writes each input through the one writer of ``p2ag run`` (RunOutput): run.json,
a lock, rollback of a failed input, and ``--out-bag`` / ``--rerun`` per input."""

from __future__ import annotations

import fcntl
import json
import os


from .conftest import COMMON, frame_files, frame_jsons, p2ag, read_summary


def test_each_input_gets_run_json_and_a_failed_input_leaves_no_partial_files(batch_inputs, tmp_path, batch):
    out = tmp_path / "out"
    res = batch("--inputs", batch_inputs["row0"], batch_inputs["bad"], "--out", out, "--workers", "1", *COMMON)
    assert res.returncode == 1
    run = json.loads((out / "row0" / "run.json").read_text())
    assert run["format"] == "p2ag-run-v1" and run["status"] == "complete" and run["frames"] == 4 and run["written"] == 4
    assert run["input"] == str(batch_inputs["row0"]) and run["segmenter"] == "classical"
    assert not (out / "row0" / ".p2ag-run.lock").exists()
    # the corrupt input fails its check before anything is written: its folder is not made
    assert not (out / "bad").exists()
    assert [r["status"] for r in read_summary(out)["inputs"]] == ["ok", "error"]


def test_the_batch_folder_of_an_input_matches_p2ag_run(batch_inputs, tmp_path, batch):
    out = tmp_path / "out"
    assert batch("--inputs", batch_inputs["row1"], "--out", out, "--workers", "1", *COMMON).returncode == 0
    ref = p2ag("run", "--frames", batch_inputs["row1"], "--out", tmp_path / "ref", *COMMON)
    assert ref.returncode == 0, ref.stderr
    assert frame_files(out / "row1") == frame_files(tmp_path / "ref")
    keys = {"format", "status", "frames", "written", "segmenter", "fruit"}
    a, b = (json.loads((d / "run.json").read_text()) for d in (out / "row1", tmp_path / "ref"))
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}


def test_a_locked_input_folder_fails_that_input_in_one_line(batch_inputs, tmp_path, batch):
    out = tmp_path / "out"
    (out / "row2").mkdir(parents=True)
    fd = os.open(out / "row2" / ".p2ag-run.lock", os.O_RDWR | os.O_CREAT)
    try:
        os.write(fd, b"12345\n")
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another run is writing into it
        res = batch("--inputs", batch_inputs["row2"], batch_inputs["row0"], "--out", out, "--workers", "1", *COMMON)
    finally:
        os.close(fd)
    assert res.returncode == 1
    r = {x["name"]: x for x in read_summary(out)["inputs"]}
    assert r["row2"]["status"] == "error" and "another p2ag run (pid 12345)" in r["row2"]["error"]
    assert r["row0"]["status"] == "ok"
    assert frame_jsons(out / "row2") == []


def test_out_bag_and_rerun_per_input(batch_inputs, tmp_path, batch):
    out = tmp_path / "out"
    args = ("--inputs", batch_inputs["row0"], batch_inputs["row1"], "--out", out, "--workers", "1", "--out-bag", "--rerun", *COMMON)
    res = batch(*args)
    assert res.returncode == 0, res.stderr
    for name in ("row0", "row1"):
        bag = out / name / "bag"
        assert (bag / "metadata.yaml").is_file()
        assert (out / name / "recording.rrd").read_bytes()[:4] == b"RRF2"
        # the detections bag holds one message per frame on each p2ag topic
        from rosbags.highlevel import AnyReader

        from p2ag.io.ros_msgs import typestore

        with AnyReader([bag], default_typestore=typestore()) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/p2ag/detections_3d"] == counts["/p2ag/detections_2d"] == 4
        assert not list((out / name).glob(".*tmp*"))
    manifest = json.loads((out / "batch_manifest.json").read_text())["inputs"]
    assert manifest["row0"]["settings"]["out_bag"] is True and manifest["row0"]["settings"]["rerun"] is True
    # --force writes them again over the earlier ones (a bag is otherwise never overwritten)
    again = batch(*args, "--force")
    assert again.returncode == 0, again.stderr
    assert (out / "row0" / "bag" / "metadata.yaml").is_file()
    # without the options, the settings are the old ones (older manifests still match)
    plain = batch("--inputs", batch_inputs["row0"], "--out", out, "--workers", "1", *COMMON)
    assert plain.returncode == 0
    assert "out_bag" not in json.loads((out / "batch_manifest.json").read_text())["inputs"]["row0"]["settings"]
    assert not (out / "row0" / "bag").exists() and not (out / "row0" / "recording.rrd").exists()
