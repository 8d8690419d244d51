"""Inputs of ``p2ag batch``: kinds, names, globs and fingerprints."""

from __future__ import annotations

import os

import pytest

from p2ag.batch.inputs import expand_inputs, fingerprint, input_kind, open_input, output_names
from p2ag.errors import InputError


def test_bags_are_told_from_frame_folders_and_a_broken_one_fails_in_one_line(tmp_path):
    bag_dir = tmp_path / "rosbag2_row3"
    bag_dir.mkdir()
    (bag_dir / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    mcap = tmp_path / "row4.mcap"
    mcap.write_bytes(b"")
    frames = tmp_path / "frames"
    frames.mkdir()
    assert [input_kind(p) for p in (bag_dir, mcap, frames)] == ["bag", "bag", "frames"]
    with pytest.raises(InputError, match="not a bag") as info:
        open_input(mcap)
    assert info.value.path == mcap
    with pytest.raises(InputError, match="cannot be read as a bag"):
        open_input(bag_dir)
    with pytest.raises(InputError, match="camera.json"):
        open_input(frames)


def test_names_are_unique_and_stay_clear_of_the_summary_files(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"")
    paths = [tmp_path / "a" / "row", tmp_path / "b" / "row", tmp_path / "x.mcap", tmp_path / "summary.json", tmp_path / "row_2"]
    assert output_names(paths) == ["row", "row_2", "x", "summary.json_2", "row_2_2"]


def test_globs_expand_sorted_and_repeats_are_dropped(tmp_path):
    for n in ("r2", "r1", "q"):
        (tmp_path / n).mkdir()
    got = expand_inputs([str(tmp_path / "r*"), str(tmp_path / "r1"), str(tmp_path / "none*")])
    assert got == [tmp_path / "r1", tmp_path / "r2", tmp_path / "none*"]


def test_fingerprint_changes_with_any_file(tmp_path):
    (tmp_path / "rgb").mkdir()
    f = tmp_path / "rgb" / "a.png"
    f.write_bytes(b"1234")
    first = fingerprint(tmp_path)
    assert fingerprint(tmp_path) == first
    os.utime(f, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns + 1000))
    second = fingerprint(tmp_path)
    assert second != first
    (tmp_path / "rgb" / "b.png").write_bytes(b"")
    assert fingerprint(tmp_path) not in (first, second)


def test_every_segmenter_of_p2ag_run_is_accepted(tmp_path):
    """The batch takes the segmenter names p2ag run takes (p2ag.choices), the int8 model included."""
    from p2ag.batch.runner import check_settings
    from p2ag.batch.worker import RunSettings
    from p2ag.choices import SEGMENTER_CHOICES
    from p2ag.errors import InputError

    assert "yolact-int8" in SEGMENTER_CHOICES
    for name in SEGMENTER_CHOICES:
        check_settings("local", 1, name, RunSettings(name, None, None, True, False))
    with pytest.raises(InputError) as info:
        check_settings("local", 1, "yolo", RunSettings("yolo", None, None, True, False))
    assert info.value.option == "segmenter" and "got 'yolo'" in str(info.value)
