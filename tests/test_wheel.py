"""The built wheel, installed as a user would, outside the checkout.

The fast test builds the wheel (``pip wheel --no-deps --no-build-isolation``), checks that it holds
every shipped model, installs it with ``--no-deps`` into a fresh virtual environment that sees only
the core dependencies (symlinked from this interpreter's site-packages: no mujoco, rosbags,
rerun-sdk, ray or torch, and no editable p2ag), and from a folder outside the checkout runs
``p2ag models``, ``p2ag run`` on a frame folder, and ``p2ag run --bag`` (which needs the ros
extra). No network. The slow test does the same with a plain ``pip install WHEEL`` that resolves
the core dependencies from the package index (it skips when no index answers).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement


REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "src" / "p2ag" / "models"
OPTIONAL = {"mujoco", "rosbags", "rerun-sdk", "ray", "torch", "p2ag"}


def core_requirements() -> list[str]:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]


def core_distributions() -> set[str]:
    """The installed distributions the core needs: its dependencies and theirs (no extras)."""
    seen: set[str] = set()
    todo = [Requirement(r) for r in core_requirements()]
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        dist = metadata.distribution(req.name)
        name = dist.metadata["Name"].lower().replace("_", "-")
        if name in seen:
            continue
        seen.add(name)
        todo.extend(Requirement(r) for r in dist.requires or [])
    return seen


def link_core_site_packages(folder: Path) -> set[str]:
    """Symlink into ``folder`` the top-level files of every core distribution (and its .dist-info)."""
    folder.mkdir()
    names = core_distributions()
    assert not names & OPTIONAL, f"the core pulls in an optional package: {names & OPTIONAL}"
    for name in names:
        dist = metadata.distribution(name)
        site = Path(dist.locate_file(""))
        for f in dist.files or []:
            top = f.parts[0]
            if top in ("..", "__pycache__") or top.endswith(".pth"):
                continue
            target = folder / top
            if not target.exists() and (site / top).exists():
                target.symlink_to(site / top)
    return names


def build_wheel(dest: Path) -> Path:
    """``pip wheel --no-deps --no-build-isolation`` of a copy of the checkout (no build/ left in it)."""
    src = dest / "src-copy"
    shutil.copytree(REPO / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", ".", "-w", str(dest)],
                         cwd=src, capture_output=True, text=True, timeout=300, env=_clean_env())
    assert res.returncode == 0, res.stderr
    (wheel,) = dest.glob("p2ag-*.whl")
    return wheel


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def check_installed(venv: Path, work: Path, frames_src: Path) -> None:
    """From ``work`` (outside the checkout): the installed p2ag is the wheel's, runs, and names the ros extra."""
    bindir = venv / "bin"
    env = _clean_env()

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(a) for a in args], cwd=work, capture_output=True, text=True, timeout=300, env=env)

    where = run(bindir / "python", "-c", "import p2ag, p2ag.models as m; print(p2ag.__file__); print(m.MODELS_DIR)")
    assert where.returncode == 0, where.stderr
    pkg, models_dir = (Path(p) for p in where.stdout.split())
    assert venv in pkg.parents and REPO not in pkg.parents
    for name in ("rosbags", "rerun", "ray", "torch", "mujoco"):
        assert run(bindir / "python", "-c", f"import {name}").returncode != 0, f"{name} is importable in the core venv"

    listed = run(bindir / "p2ag", "models", "--json")
    assert listed.returncode == 0, listed.stderr
    shipped = sorted(p.name for p in SHIPPED.iterdir() if p.suffix in (".onnx", ".npz", ".json"))
    got = json.loads(listed.stdout)
    assert [m["name"] for m in got] == shipped
    assert all(Path(m["path"]).parent == models_dir and m["card"] for m in got)

    frames = Path(shutil.copytree(frames_src, work / "frames"))
    res = run(bindir / "p2ag", "run", "--frames", "frames", "--out", "out")
    assert res.returncode == 0, res.stderr
    data = json.loads((work / "out" / "f0.json").read_text())
    assert data["frame"] == "f0" and len(data["fruits"]) >= 1
    assert all(f["label"] in ("ripe", "half_ripe", "unripe", "rotten") for f in data["fruits"])
    run_json = json.loads((work / "out" / "run.json").read_text())
    assert run_json["status"] == "complete" and run_json["segmenter"] == "yolact-int8"  # the shipped int8 ONNX model was found
    assert (work / "out" / "f0_overlay.png").is_file()
    assert frames.is_dir()

    bag = run(bindir / "p2ag", "run", "--bag", "x", "--out", "out2")
    assert bag.returncode == 2
    assert bag.stderr.strip().splitlines() == ["p2ag: error: p2ag run --bag needs the 'ros' extra: pip install 'p2ag[ros]'"]
    assert not (work / "out2").exists()


def test_the_wheel_holds_every_shipped_model_and_runs_outside_the_checkout(tmp_path, sphere_frames):
    wheel = build_wheel(tmp_path / "dist")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"p2ag/models/{p.name}" for p in SHIPPED.iterdir() if p.is_file() and p.suffix != ".pyc"}
    assert shipped <= names, f"missing from the wheel: {sorted(shipped - names)}"
    assert "p2ag/py.typed" in names
    sources = {p.relative_to(REPO / "src").as_posix() for p in (REPO / "src" / "p2ag").rglob("*.py")}
    assert sources <= names, f"modules missing from the wheel: {sorted(sources - names)}"
    meta = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "Requires-Python: >=3.11\n" in meta
    for extra in ("sim", "ros", "rerun", "ray", "train"):
        assert f"Provides-Extra: {extra}\n" in meta

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120, env=_clean_env())
    (site,) = venv.glob("lib/python*/site-packages")
    deps = tmp_path / "core-deps"
    link_core_site_packages(deps)
    (site / "core-deps.pth").write_text(f"{deps}\n")
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "-q", "--no-deps",
                          "--no-index", str(wheel)], capture_output=True, text=True, timeout=300, env=_clean_env())
    assert res.returncode == 0, res.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    check_installed(venv, work, sphere_frames)


@pytest.mark.slow
def test_pip_install_of_the_wheel_resolves_the_core_from_the_index(tmp_path, sphere_frames):
    wheel = build_wheel(tmp_path / "dist")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300, env=_clean_env())
    res = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)], capture_output=True, text=True,
                         timeout=1800, env=_clean_env())
    if res.returncode != 0 and ("Could not find a version" in res.stderr or "NewConnectionError" in res.stderr
                                or "No matching distribution" in res.stderr):
        pytest.skip(f"no package index answers here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    check_installed(venv, work, sphere_frames)
