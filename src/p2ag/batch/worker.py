"""One worker of ``p2ag batch``: a Pipeline (one ONNX Runtime session) that takes inputs one by one.

Both engines drive the same :class:`InputWorker` in three steps, so that they give the same files:

    open(job) -> number of frames      (the whole input is checked first, as ``p2ag run`` does)
    frame(i)                           (``p2ag.pipeline.process_and_write``: NAME.json, NAME_overlay.png)
    finish() -> result                 (counts by label, unique fruits from the semantic map)

A step that fails returns the input's final ``error`` result instead (the line ``p2ag run`` prints).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

from p2ag import LABELS
from p2ag.batch.inputs import open_input
from p2ag.errors import InputError, error_line
from p2ag.mapping.semantic_map import SemanticMap
from p2ag.pipeline import Pipeline, process_and_write


@dataclass(frozen=True)
class RunSettings:
    """What ``p2ag run`` would be given besides --frames/--out; part of each input's manifest entry."""

    segmenter: str = "auto"
    model_path: str | None = None
    classifier_path: str | None = None
    classify: bool = True
    overlays: bool = True

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class InputJob:
    index: int
    input: str  # the path as given
    name: str  # OUT/NAME
    out_dir: str


def zero_counts() -> dict[str, int]:
    return {lab: 0 for lab in LABELS}


def result_record(job: InputJob, status: str, error: str | None = None, frames: int = 0, fruits: int = 0,
                  by_label: dict[str, int] | None = None, unique_fruits: int | None = None,
                  unique_by_label: dict[str, int] | None = None, seconds: float = 0.0) -> dict[str, Any]:
    """One entry of summary.json's ``inputs`` (docs/FORMATS.md)."""
    return {"input": job.input, "name": job.name, "status": status, "error": error, "frames": frames, "fruits": fruits,
            "by_label": by_label or zero_counts(), "unique_fruits": unique_fruits, "unique_by_label": unique_by_label,
            "seconds": round(seconds, 3)}


def _remove_stale(out_dir: Path, keep: set[str]) -> None:
    """Per-frame files of an earlier run of this input that this run will not write (frames since removed),
    and the temporary files of writes that a kill cut short."""
    if not out_dir.is_dir():
        return
    for p in out_dir.iterdir():
        unfinished = p.name.startswith(".") and ".tmp" in p.name
        if p.is_file() and p.name not in keep and (unfinished or p.name.endswith("_overlay.png") or p.suffix == ".json"):
            p.unlink()


class InputWorker:
    """Holds one Pipeline, made on first use (so that a fault in it is reported per input, in one line)."""

    def __init__(self, settings: RunSettings, threads: int):
        self.settings = settings
        self.threads = threads
        self.pipeline: Pipeline | None = None
        self.job: InputJob | None = None

    def _make_pipeline(self) -> Pipeline:
        if self.pipeline is None:
            import cv2
            from threadpoolctl import threadpool_limits

            cv2.setNumThreads(self.threads)
            threadpool_limits(self.threads)
            s = self.settings
            self.pipeline = Pipeline.default(s.segmenter, None if s.model_path is None else Path(s.model_path),
                                             None if s.classifier_path is None else Path(s.classifier_path), s.classify, self.threads)
        return self.pipeline

    def prepare(self) -> None:
        """Load the pipeline now, so that a worker is ready before its first input; a fault here is
        raised again, and reported, by that input's ``open``."""
        try:
            self._make_pipeline()
        except Exception:  # noqa: BLE001
            pass

    def _fail(self, exc: BaseException) -> dict[str, Any]:
        assert self.job is not None
        rec = result_record(self.job, "error", error_line(exc), frames=self.done, seconds=time.perf_counter() - self.t0)
        self.job = None
        return rec

    # ------------------------------------------------------------------ the three steps
    def open(self, job: InputJob) -> int | dict[str, Any]:
        self.job, self.t0, self.done = job, time.perf_counter(), 0
        try:
            source = open_input(Path(job.input))
            source.check_all()
            self._make_pipeline()
            out_dir = Path(job.out_dir)
            if out_dir.exists() and not out_dir.is_dir():
                raise InputError("output path exists and is not a folder", out_dir)
            keep = {f"{n}.json" for n in source.names} | ({f"{n}_overlay.png" for n in source.names} if self.settings.overlays else set())
            _remove_stale(out_dir, keep)
            out_dir.mkdir(parents=True, exist_ok=True)
        except Exception as exc:  # noqa: BLE001 - one bad input never stops the others
            return self._fail(exc)
        self.source = source
        self.fruits = 0
        self.by_label = zero_counts()
        self.smap = SemanticMap() if source.poses else None
        return len(source.names)

    def frame(self, i: int) -> dict[str, Any] | None:
        assert self.job is not None and self.pipeline is not None
        name = self.source.names[i]
        try:
            result = process_and_write(self.pipeline, self.source, name, Path(self.job.out_dir), self.settings.overlays)
            if self.smap is not None and result.frame.T_base_cam is not None:
                self.smap.add(name, result.observations, T_base_cam=result.frame.T_base_cam, camera=result.frame.camera)
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)
        self.done += 1
        self.fruits += len(result.observations)
        for obs in result.observations:
            if obs.label in self.by_label:
                self.by_label[obs.label] += 1
        return None

    def finish(self) -> dict[str, Any]:
        assert self.job is not None
        unique = unique_by_label = None
        try:
            if self.smap is not None:
                fused = self.smap.fruits()
                unique = len(fused)
                unique_by_label = zero_counts()
                for f in fused:
                    if f.label in unique_by_label:
                        unique_by_label[f.label] += 1
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)
        rec = result_record(self.job, "ok", None, self.done, self.fruits, self.by_label, unique, unique_by_label,
                            time.perf_counter() - self.t0)
        self.job = self.source = self.smap = None
        return rec

    def run(self, job: InputJob, on_open: Callable[[int], None] | None = None,
            on_frame: Callable[[], None] | None = None) -> dict[str, Any]:
        """All three steps for one input, calling back after the check and after each frame."""
        n = self.open(job)
        if isinstance(n, dict):
            return n
        if on_open is not None:
            on_open(n)
        for i in range(n):
            failed = self.frame(i)
            if failed is not None:
                return failed
            if on_frame is not None:
                on_frame()
        return self.finish()
