"""The output folder of one input (``p2ag run``, ``p2ag plan`` and each input of ``p2ag batch``):
checked first, locked, and never left half-written. The one writer of per-frame results.

::

    with RunOutput(out_dir, input_dir, names, suffixes=(".json", "_overlay.png"), sinks=[...]) as out:
        out.write_frame(name, record, frame, observations, masks)   # NAME.json, NAME_overlay.png, every sink
        out.finish(fruit=n)          # sinks closed, then run.json says "complete"

- :meth:`RunOutput.check` (run by the constructor, before anything is written): the folder is
  not inside the input folder, is not a file, every output name fits the file system's name
  limit and no output name is taken by a folder;
- a lock (``OUT/.p2ag-run.lock``, ``flock``: released by the kernel even after SIGKILL) makes a
  second run into the same folder fail with one line while the first one writes;
- ``OUT/run.json`` says ``"status": "incomplete"`` from the first write until :meth:`finish`
  makes it ``"complete"``, so a run killed half-way is never mistaken for a finished one;
- on an error or an interruption (Ctrl-C, SIGTERM) every file this run wrote is removed again,
  every sink is aborted (it leaves nothing), and so is the folder when this run created it;
  otherwise run.json says ``"failed"``;
- ``sinks`` (e.g. ``--out-bag``, ``--rerun``): factories of :class:`FrameSink` writers, called once
  the folder is locked; each gets every frame (:meth:`RunOutput.write_frame`), is closed by
  :meth:`RunOutput.finish` and aborted on failure;
- ``replace_stale`` (``p2ag batch``, which writes an input into the same folder again): per-frame
  files of an earlier run that this run will not write, and temporary files of writes a kill cut
  short, are removed once the lock is held.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import time
from enum import StrEnum
from pathlib import Path
from typing import Callable, Iterable, Mapping, Protocol, Sequence

import numpy as np

from p2ag.errors import InputError
from p2ag.io.atomic import TMP_PREFIX, TMP_SUFFIX, write_image, write_json
from p2ag.jsontypes import JsonObject, JsonValue
from p2ag.io.overlay import draw_overlay
from p2ag.types import Frame, FruitObservation

MANIFEST = "run.json"
LOCK = ".p2ag-run.lock"
FORMAT = "p2ag-run-v1"
JSON_SUFFIX = ".json"
OVERLAY_SUFFIX = "_overlay.png"


class RunStatus(StrEnum):
    """run.json's ``status`` (a ``str``: it compares and serialises as its value)."""

    INCOMPLETE = "incomplete"  # from the first write until finish (and after SIGKILL or a power cut)
    COMPLETE = "complete"
    FAILED = "failed"  # an error or interruption removed what the run wrote (run.json then has "error")


class FrameSink(Protocol):
    """A writer that gets every frame of a run besides its JSON and overlay (``--out-bag``:
    :class:`p2ag.io.rosbag_write.DetectionBagWriter`, ``--rerun``: :class:`p2ag.io.rerun_log.RerunRecording`).
    It writes atomically: nothing is in place before :meth:`close`, and :meth:`abort` leaves nothing."""

    def add(self, frame: Frame, observations: list[FruitObservation], overlay_rgb: np.ndarray | None,
            extras: Mapping[str, JsonValue] | None = None) -> None: ...

    def close(self) -> None: ...

    def abort(self) -> None: ...


SinkFactory = Callable[[], FrameSink]


def name_max(folder: Path) -> int:
    """The longest file name (bytes) the file system of ``folder`` (or its nearest existing parent) takes."""
    p = folder
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return int(os.pathconf(p, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def is_inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is ``folder`` or lies under it (symlinks resolved)."""
    p, f = path.resolve(), folder.resolve()
    return p == f or f in p.parents


def _is_temporary(path: Path) -> bool:
    return path.name.startswith(TMP_PREFIX) and TMP_SUFFIX in path.name


class RunOutput:
    """See the module documentation."""

    def __init__(self, out_dir: Path, input_dir: Path | None, names: Sequence[str], suffixes: Iterable[str],
                 meta: Mapping[str, JsonValue] | None = None, sinks: Sequence[SinkFactory] = (), replace_stale: bool = False):
        self.out_dir = Path(out_dir)
        self.input_dir = input_dir
        self.names = list(names)
        self.suffixes = tuple(suffixes)
        self.meta = dict(meta or {})
        self.written: list[Path] = []
        self.sink_factories = list(sinks)
        self.sinks: list[FrameSink] = []
        self.replace_stale = replace_stale
        self._created = False
        self._lock_fd: int | None = None
        self.check()

    @property
    def overlays(self) -> bool:
        """Whether each frame gets ``NAME_overlay.png``."""
        return OVERLAY_SUFFIX in self.suffixes

    # ------------------------------------------------------------------ before anything is written
    def check(self) -> None:
        out = self.out_dir
        if self.input_dir is not None and is_inside(out, self.input_dir):
            raise InputError(f"may not be inside the input folder {self.input_dir}", out, option="out_dir")
        if out.exists() and not out.is_dir():
            raise InputError("output path exists and is not a folder", out)
        limit = name_max(out)
        for name in self.names:
            for suffix in self.suffixes:
                if len(f"{name}{suffix}".encode("utf-8", "surrogateescape")) > limit:
                    raise InputError(f"frame name '{name[:40]}...' ({len(name)} characters) is too long for an "
                                     f"output file name here (at most {limit} bytes with '{suffix}')", out)
            for suffix in self.suffixes:
                target = out / f"{name}{suffix}"
                if target.is_dir() or (target.exists() and not target.is_file()):
                    raise InputError("an output file name is taken by a folder or a special file", target)
        for reserved in (MANIFEST, LOCK):
            target = out / reserved
            if target.exists() and not target.is_file():
                raise InputError("an output file name is taken by a folder or a special file", target)
        self._refuse_if_locked()

    def _refuse_if_locked(self) -> None:
        """Fail early (before the long input check) when another run holds the lock; takes nothing."""
        path = self.out_dir / LOCK
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except BlockingIOError:
            self._busy(path)
        finally:
            os.close(fd)

    def _busy(self, path: Path) -> None:
        try:
            holder = path.read_text().strip() or "?"
        except OSError:
            holder = "?"
        raise InputError(f"another p2ag run (pid {holder}) is writing into this folder; wait for it or choose "
                         "another `out_dir`", self.out_dir, mentions=("out_dir",)) from None

    # ------------------------------------------------------------------ lock
    def _acquire(self) -> None:
        path = self.out_dir / LOCK
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            st, now = os.fstat(fd), os.stat(path)  # the file may have been replaced since we opened it
            if (st.st_ino, st.st_dev) != (now.st_ino, now.st_dev):
                raise BlockingIOError(errno.EAGAIN, "lock file replaced")
        except (BlockingIOError, FileNotFoundError):
            os.close(fd)
            self._busy(path)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def _release(self) -> None:
        if self._lock_fd is None:
            return
        try:
            (self.out_dir / LOCK).unlink()
        except OSError:
            pass
        os.close(self._lock_fd)  # closing releases the flock
        self._lock_fd = None

    # ------------------------------------------------------------------ context
    def open(self) -> "RunOutput":
        """Create and lock the folder, write run.json ("incomplete"), open the sinks (what ``with`` does)."""
        try:
            if not self.out_dir.is_dir():
                self.out_dir.mkdir(parents=True)
                self._created = True
            self._acquire()
            if self.replace_stale:
                self._remove_stale()
            self._manifest(RunStatus.INCOMPLETE)
        except InputError:
            self._release()
            self._undo_folder()
            raise
        except OSError as exc:
            self._release()
            self._undo_folder()
            raise OSError(exc.errno, exc.strerror or str(exc), exc.filename or str(self.out_dir)) from None
        self.add_sinks(self.sink_factories)
        return self

    def add_sinks(self, factories: Sequence[SinkFactory]) -> None:
        """Open more sinks into the open run (a sink that fails to open rolls the run back)."""
        try:
            for make in factories:
                self.sinks.append(make())
        except BaseException as exc:
            self.close(exc)
            raise

    def close(self, exc: BaseException | None = None) -> None:
        """Release the folder; with ``exc`` (the run failed) roll back first (what leaving ``with`` does)."""
        try:
            if exc is not None:
                self.rollback(exc)
        finally:
            self._release()
            if exc is not None:
                self._undo_folder()

    def __enter__(self) -> "RunOutput":
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(exc if exc_type is not None else None)

    def _remove_stale(self) -> None:
        """Per-frame files (of this run's suffixes) that this run will not write, and cut-short temporary files."""
        keep = {f"{n}{s}" for n in self.names for s in self.suffixes}
        per_frame = (JSON_SUFFIX, OVERLAY_SUFFIX)
        for p in self.out_dir.iterdir():
            if not p.is_file() or p.name in keep or p.name in (MANIFEST, LOCK):
                continue
            if _is_temporary(p) or (p.name.startswith(".") and ".tmp" in p.name) or p.name.endswith(per_frame):
                p.unlink()

    def _undo_folder(self) -> None:
        """Remove the folder this run created, unless something not of this run's making is in it
        (temporary files of an interrupted atomic write are this run's)."""
        if self._created and self.out_dir.is_dir():
            leftovers = [p for p in self.out_dir.iterdir() if p.name not in (LOCK, MANIFEST) and not _is_temporary(p)]
            if not leftovers:
                shutil.rmtree(self.out_dir, ignore_errors=True)

    # ------------------------------------------------------------------ writing
    def _manifest(self, status: RunStatus, **extra: JsonValue) -> None:
        data = {"format": FORMAT, "status": status.value, "frames": len(self.names), **self.meta,
                "written": len(self.written), "time_unix": round(time.time(), 3), **extra}
        write_json(self.out_dir / MANIFEST, data)

    # A file is recorded before it is written: an interruption that lands between the rename and
    # the bookkeeping must not leave a file the rollback does not know of.
    def write_json(self, name: str, data: JsonValue) -> None:
        path = self.out_dir / name
        self.written.append(path)
        write_json(path, data)

    def will_write(self, names: Iterable[str]) -> list[Path]:
        """Files that code outside this class writes into the folder (atomically), recorded first so
        that a rollback removes them too; returns their paths."""
        paths = [self.out_dir / n for n in names]
        self.written.extend(paths)
        return paths

    def write_frame(self, name: str, record: JsonObject, frame: Frame, observations: list[FruitObservation],
                    masks: np.ndarray | None, extras: Mapping[str, JsonValue] | None = None) -> None:
        """One frame's results: ``NAME.json`` (``record`` with ``extras`` merged in), ``NAME_overlay.png``
        when overlays are on, and every sink's :meth:`FrameSink.add`."""
        extras = dict(extras or {})
        self.write_json(f"{name}{JSON_SUFFIX}", {**record, **extras})
        overlay = draw_overlay(frame.rgb, observations, masks) if (self.overlays or self.sinks) else None
        if self.overlays:
            self.write_image(f"{name}{OVERLAY_SUFFIX}", overlay)
        for sink in self.sinks:
            sink.add(frame, observations, overlay, extras)

    def write_image(self, name: str, image: np.ndarray) -> None:
        path = self.out_dir / name
        self.written.append(path)
        write_image(path, image)

    def finish(self, **summary: JsonValue) -> None:
        """Close the sinks (their files go into place), then mark the run complete in run.json (the last write)."""
        while self.sinks:
            self.sinks[0].close()
            self.sinks.pop(0)
        self._manifest(RunStatus.COMPLETE, **summary)

    def keep_incomplete(self, **summary: JsonValue) -> None:
        """End a stream that failed part-way (a camera unplugged) keeping what it wrote: the sinks are
        closed (their files go into place), and run.json says "incomplete" with ``summary`` (the error,
        the counts)."""
        while self.sinks:
            self.sinks[0].close()
            self.sinks.pop(0)
        self._manifest(RunStatus.INCOMPLETE, **summary)

    def rollback(self, exc: BaseException | None = None) -> None:
        """Abort the sinks and remove every file this run wrote; run.json then says "failed" (or goes with the folder)."""
        for sink in self.sinks:
            try:
                sink.abort()
            except Exception:  # noqa: BLE001 - the other files are removed anyway
                pass
        self.sinks = []
        for path in self.written:
            try:
                path.unlink()
            except OSError:
                pass
        self.written = []
        for path in self.out_dir.glob(f"{TMP_PREFIX}*{TMP_SUFFIX}*"):  # an atomic write cut short by a signal
            try:
                path.unlink()
            except OSError:
                pass
        if self._created:
            try:
                (self.out_dir / MANIFEST).unlink()
            except OSError:
                pass
            return
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else " ".join(str(exc).split())[:300]
        try:
            self._manifest(RunStatus.FAILED, error=reason)
        except (OSError, ValueError):
            pass
