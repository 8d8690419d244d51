"""The inputs of ``p2ag batch``: expanding globs, naming outputs, telling frame folders from bags.

An input is a frame folder (``p2ag.io.frames``) or a ROS 2 bag. :func:`open_input` is the one
place that turns a path into a frame source (``names``, ``load(name)``, ``check_all()``,
``poses``, ``has_depth``, the interface of :class:`~p2ag.io.frames.FrameFolder`).
"""

from __future__ import annotations

import glob
import hashlib
import os
from pathlib import Path

from p2ag.errors import InputError
from p2ag.extras import require
from p2ag.io.frames import FrameFolder
from p2ag.io.rosbag import BagFrames, count_bag_frames
from p2ag.io.source import FrameSource

BAG_SUFFIXES = (".mcap", ".db3", ".bag")
# files of OUT itself: an input may not take one of these names
RESERVED_NAMES = frozenset({"summary.json", "summary.csv", "summary.png", "batch_manifest.json"})


def expand_inputs(patterns: list[str]) -> list[Path]:
    """Each PATH as given, or the sorted paths its glob matches; repeats (the same folder twice) are dropped.

    A pattern that matches nothing stays as it is, so that it is reported as a missing input.
    """
    paths: list[Path] = []
    seen: set[str] = set()
    for pattern in patterns:
        matches = sorted(glob.glob(pattern)) if glob.has_magic(pattern) else []
        for p in matches or [pattern]:
            key = os.path.realpath(p)
            if key not in seen:
                seen.add(key)
                paths.append(Path(p))
    return paths


def input_kind(path: Path) -> str:
    """``"bag"`` for a ROS 2 bag (a folder with metadata.yaml, or a .mcap/.db3/.bag file), else ``"frames"``."""
    if path.is_dir():
        return "bag" if (path / "metadata.yaml").is_file() else "frames"
    return "bag" if path.suffix.lower() in BAG_SUFFIXES else "frames"


def open_input(path: Path) -> FrameSource:
    """The frame source of one input: a FrameFolder, or a bag's :class:`p2ag.io.rosbag.BagFrames`
    (topics found by type, base frame ``base_link``, as ``p2ag run --bag`` without options)."""
    if input_kind(path) == "bag":
        require("ros", "p2ag batch with a bag input")
        return BagFrames.open(path)
    return FrameFolder.open(path)


def count_frames(path: Path) -> int:
    """How many frames an input holds, cheaply (no image is read); 0 when it cannot be opened."""
    try:
        if input_kind(path) == "bag":
            return count_bag_frames(path)
        return len(open_input(path).names)
    except (InputError, OSError):
        return 0


def output_names(paths: list[Path]) -> list[str]:
    """OUT/NAME for each input: its folder or bag name, with ``_2``, ``_3``... where names clash."""
    taken: set[str] = set(RESERVED_NAMES)
    names = []
    for p in paths:
        base = p.stem if p.is_file() and p.suffix.lower() in BAG_SUFFIXES else p.name
        base = base or Path(os.path.realpath(p)).name or "input"
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        names.append(name)
    return names


def fingerprint(path: Path) -> str:
    """A hash of every file under ``path`` (relative name, size, mtime); changes when any file does."""
    h = hashlib.sha256()
    if path.is_file():
        st = path.stat()
        h.update(f"{path.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    elif path.is_dir():
        for root, dirs, files in os.walk(path):
            dirs.sort()
            for f in sorted(files):
                full = Path(root) / f
                try:
                    st = full.stat()
                except OSError:
                    continue
                h.update(f"{full.relative_to(path).as_posix()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    else:
        h.update(b"missing")
    return h.hexdigest()
