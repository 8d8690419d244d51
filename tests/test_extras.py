"""The core without the extras: ``p2ag run`` on a frame folder works, and an option that needs a
missing extra says which one in one line (exit 2), before anything is written."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from p2ag.errors import InputError
from p2ag.extras import EXTRAS, missing_extra_message, require

# the import names of every optional package (the extras' modules and what they pull in)
BLOCKED = ("mujoco", "mink", "rosbags", "rerun", "ray", "torch", "torchvision", "onnx", "onnxscript", "mcap", "mcap_ros2")


def run_without_extras(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """``p2ag ARGS`` in a fresh interpreter where none of the optional packages can be imported."""
    code = textwrap.dedent(f"""
        import sys
        for name in {BLOCKED!r}:
            sys.modules[name] = None  # import raises ModuleNotFoundError, as if not installed
        from p2ag.cli import main
        main({list(map(str, args))!r})
    """)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.fixture
def frames(sphere_frames):
    return sphere_frames


def test_require_names_the_extra_of_a_missing_module(monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags", None)
    with pytest.raises(InputError) as e:
        require("ros", "p2ag run --bag")
    assert str(e.value) == "p2ag run --bag needs the 'ros' extra: pip install 'p2ag[ros]'"
    assert str(e.value) == missing_extra_message("ros", "p2ag run --bag")


def test_require_returns_an_installed_module():
    assert require("ros", "x").__name__ == "rosbags"
    with pytest.raises(ValueError):
        require("nope", "x")
    assert set(EXTRAS) == {"sim", "ros", "rerun", "ray", "train", "realsense", "foxglove"}


def test_the_extras_are_the_ones_pyproject_declares():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    declared = project["optional-dependencies"]
    assert set(EXTRAS) <= set(declared)
    core = " ".join(project["dependencies"])
    for pkg in ("mujoco", "rosbags", "rerun", "ray", "torch"):
        assert pkg not in core


def test_run_on_a_frame_folder_needs_no_extra(frames, tmp_path):
    out = tmp_path / "out"
    res = run_without_extras("run", "--frames", frames, "--out", out, "--segmenter", "yolact")
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "f0.json").read_text())
    assert data["frame"] == "f0" and len(data["fruits"]) >= 1
    assert json.loads((out / "run.json").read_text())["status"] == "complete"


@pytest.mark.parametrize("args, line", [
    (["run", "--bag", "x", "--out", "{out}"], "p2ag run --bag needs the 'ros' extra: pip install 'p2ag[ros]'"),
    (["run", "--frames", "{frames}", "--out", "{out}", "--out-bag", "{tmp}/b"], "--out-bag needs the 'ros' extra: pip install 'p2ag[ros]'"),
    (["run", "--frames", "{frames}", "--out", "{out}", "--rerun", "{tmp}/r.rrd"], "--rerun needs the 'rerun' extra: pip install 'p2ag[rerun]'"),
    (["plan", "--bag", "x", "--out", "{out}"], "p2ag plan --bag needs the 'ros' extra: pip install 'p2ag[ros]'"),
    (["batch", "--inputs", "{frames}", "--out", "{out}", "--engine", "ray"], "--engine ray needs the 'ray' extra: pip install 'p2ag[ray]'"),
    (["simulate", "--out", "{out}", "--plants", "1"], "p2ag simulate needs the 'sim' extra: pip install 'p2ag[sim]'"),
    (["demo", "--out", "{out}"], "p2ag demo needs the 'sim' extra: pip install 'p2ag[sim]'"),
    (["eval", "harvest", "--out", "{tmp}/r.json"], "p2ag eval harvest needs the 'sim' extra: pip install 'p2ag[sim]'"),
])
def test_an_option_that_needs_a_missing_extra_says_which_in_one_line(args, line, frames, tmp_path):
    fill = {"frames": str(frames), "out": str(tmp_path / "out"), "tmp": str(tmp_path)}
    res = run_without_extras(*[a.format(**fill) for a in args])
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [f"p2ag: error: {line}"]
    assert not (tmp_path / "out").exists()


def test_check_finds_without_importing(monkeypatch):
    from p2ag.extras import available, check

    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    check("sim", "p2ag simulate")
    assert "mujoco" not in sys.modules  # found, not imported
    monkeypatch.setitem(sys.modules, "mujoco", None)
    assert not available("sim")
    with pytest.raises(InputError, match=r"^p2ag simulate needs the 'sim' extra: pip install 'p2ag\[sim\]'$"):
        check("sim", "p2ag simulate")
