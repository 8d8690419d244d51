"""RunOutput as the one writer of per-frame results: NAME.json, NAME_overlay.png and the sinks,
with the sinks closed on finish and aborted on rollback; stale files replaced for batch."""

from __future__ import annotations

import json

import pytest

from p2ag.io.run_output import FrameSink, RunOutput
from p2ag.synthetic import example_scene


class Recorder:
    """A sink that keeps what it was given."""

    def __init__(self, log: list[str]):
        self.log = log

    def add(self, frame, observations, overlay_rgb, extras=None) -> None:
        self.log.append(f"add {frame.name} {overlay_rgb.shape if overlay_rgb is not None else None} {sorted(extras or {})}")

    def close(self) -> None:
        self.log.append("close")

    def abort(self) -> None:
        self.log.append("abort")


def _frame():
    frame, _, _ = example_scene(0, 64, 48)
    return frame


def test_write_frame_writes_record_overlay_and_feeds_the_sinks(tmp_path):
    log: list[str] = []
    frame = _frame()
    sink: FrameSink = Recorder(log)
    with RunOutput(tmp_path / "out", None, ["a"], (".json", "_overlay.png"), {"segmenter": "x"}, sinks=[lambda: sink]) as out:
        out.write_frame("a", {"frame": "a", "fruits": []}, frame, [], None, {"stamp_ns": 5})
        assert log == ["add example (48, 64, 3) ['stamp_ns']"]
        out.finish(fruit=0)
    assert log[-1] == "close"
    assert json.loads((tmp_path / "out" / "a.json").read_text()) == {"frame": "a", "fruits": [], "stamp_ns": 5}
    assert (tmp_path / "out" / "a_overlay.png").is_file()
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["status"] == "complete" and run["written"] == 2 and run["segmenter"] == "x"


def test_a_failure_aborts_the_sinks_and_removes_every_file_written(tmp_path):
    log: list[str] = []
    frame = _frame()
    with pytest.raises(RuntimeError):
        with RunOutput(tmp_path / "out", None, ["a", "b"], (".json",), sinks=[lambda: Recorder(log)]) as out:
            out.write_frame("a", {"frame": "a"}, frame, [], None)
            (path,) = out.will_write(["map.json"])
            path.write_text("{}")
            raise RuntimeError("boom")
    assert log[-1] == "abort" and "close" not in log
    assert not (tmp_path / "out").exists()


def test_a_sink_that_fails_to_open_rolls_back(tmp_path):
    def broken() -> FrameSink:
        raise OSError(13, "Permission denied", "x.rrd")

    with pytest.raises(OSError):
        with RunOutput(tmp_path / "out", None, ["a"], (".json",), sinks=[broken]):
            pass
    assert not (tmp_path / "out").exists()


def test_replace_stale_removes_earlier_per_frame_files_and_cut_short_writes(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.json", "gone.json", "gone_overlay.png", ".p2ag-x.tmp-1", "notes.txt"):
        (out / name).write_text("old")
    with RunOutput(out, None, ["a"], (".json",), replace_stale=True) as o:
        o.write_json("a.json", {"frame": "a"})
        o.finish()
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "notes.txt", "run.json"]
    assert json.loads((out / "a.json").read_text())["frame"] == "a"
