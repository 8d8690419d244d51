"""One worker of ``p2ag batch``: a Pipeline (one ONNX Runtime session) that takes inputs one by one.

Both engines drive the same :class:`InputWorker` in three steps, so that they give the same files:

    open(job) -> number of frames      (the whole input is checked first, as ``p2ag run`` does)
    frame(i)                           (``p2ag.pipeline.process_and_write``: NAME.json, NAME_overlay.png, sinks)
    finish() -> result                 (counts by label, unique fruits from the semantic map)

Each input's folder is written through the one writer of ``p2ag run``
(:class:`p2ag.io.run_output.RunOutput`): locked, with run.json, and rolled back when the input
fails, so a failed input leaves no partial files (an earlier run's stale per-frame files are
removed first). With ``out_bag`` / ``rerun`` each input also gets ``OUT/NAME/bag/`` (its detections
as a ROS 2 bag, MCAP) and ``OUT/NAME/recording.rrd``, as ``p2ag run --out-bag`` / ``--rerun`` write them.

A step that fails returns the input's final ``error`` result instead (the line ``p2ag run`` prints).
"""

from __future__ import annotations

import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from p2ag.batch.inputs import open_input
from p2ag.batch.results import InputResult, InputStatus, zero_counts
from p2ag.errors import error_line
from p2ag.io.run_output import JSON_SUFFIX, OVERLAY_SUFFIX, RunOutput
from p2ag.io.source import FrameSource
from p2ag.jsontypes import JsonObject
from p2ag.mapping.semantic_map import SemanticMap
from p2ag.pipeline import Pipeline, process_and_write
from p2ag.io.sinks import make_sinks

BAG_NAME = "bag"  # OUT/NAME/bag/: the input's detections (``out_bag``)
RERUN_NAME = "recording.rrd"  # OUT/NAME/recording.rrd (``rerun``)


@dataclass(frozen=True)
class RunSettings:
    """What ``p2ag run`` would be given besides --frames/--out; part of each input's manifest entry."""

    segmenter: str = "auto"
    model_path: str | None = None
    classifier_path: str | None = None
    classify: bool = True
    overlays: bool = True
    out_bag: bool = False  # each input's detections as OUT/NAME/bag/ (p2ag run --out-bag)
    rerun: bool = False  # each input's rerun recording OUT/NAME/recording.rrd (p2ag run --rerun)

    def to_json(self) -> JsonObject:
        """The manifest's ``settings`` (``out_bag`` / ``rerun`` only when on, so older manifests still match)."""
        data = asdict(self)
        for key in ("out_bag", "rerun"):
            if not data[key]:
                del data[key]
        return data


@dataclass(frozen=True)
class InputJob:
    index: int
    input: str  # the path as given
    name: str  # OUT/NAME
    out_dir: str


def result_record(job: InputJob, status: str, error: str | None = None, frames: int = 0, fruits: int = 0,
                  by_label: dict[str, int] | None = None, unique_fruits: int | None = None,
                  unique_by_label: dict[str, int] | None = None, seconds: float = 0.0) -> InputResult:
    """One entry of summary.json's ``inputs`` (docs/FORMATS.md)."""
    return InputResult(job.input, job.name, InputStatus(status), error, frames, fruits, by_label or zero_counts(), unique_fruits,
                       unique_by_label, seconds)


def _remove_old_sink_outputs(out_dir: Path) -> None:
    """The bag and recording an earlier run of this input wrote (this run writes them anew, or not at all)."""
    bag, rrd = out_dir / BAG_NAME, out_dir / RERUN_NAME
    if bag.is_dir() and (bag / "metadata.yaml").is_file():
        shutil.rmtree(bag)
    if rrd.is_file():
        rrd.unlink()


class InputWorker:
    """Holds one Pipeline, made on first use (so that a fault in it is reported per input, in one line)."""

    def __init__(self, settings: RunSettings, threads: int):
        self.settings = settings
        self.threads = threads
        self.pipeline: Pipeline | None = None
        self.job: InputJob | None = None
        self.output: RunOutput | None = None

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

    def _fail(self, exc: BaseException) -> InputResult:
        assert self.job is not None
        if self.output is not None:  # roll back: a failed input leaves no partial files
            try:
                self.output.close(exc)
            except Exception:  # noqa: BLE001 - the error reported is the first one
                pass
            self.output = None
        rec = result_record(self.job, "error", error_line(exc), frames=self.done, seconds=time.perf_counter() - self.t0)
        self.job = None
        return rec

    # ------------------------------------------------------------------ the three steps
    def open(self, job: InputJob) -> int | InputResult:
        self.job, self.t0, self.done = job, time.perf_counter(), 0
        try:
            out_dir = Path(job.out_dir)
            suffixes = (JSON_SUFFIX, OVERLAY_SUFFIX) if self.settings.overlays else (JSON_SUFFIX,)
            RunOutput(out_dir, Path(job.input), [], suffixes)  # cheap output checks before the input is read
            source = open_input(Path(job.input))
            source.check_all()
            pipeline = self._make_pipeline()
            s = self.settings
            output = RunOutput(out_dir, Path(job.input), source.names, suffixes,
                               {"input": job.input, "segmenter": pipeline.segmenter.name}, replace_stale=True)
            output.open()
            self.output = output
            _remove_old_sink_outputs(out_dir)
            output.add_sinks(make_sinks(out_dir / BAG_NAME if s.out_bag else None, out_dir / RERUN_NAME if s.rerun else None))
        except Exception as exc:  # noqa: BLE001 - one bad input never stops the others
            return self._fail(exc)
        self.source: FrameSource | None = source
        self.fruits = 0
        self.by_label = zero_counts()
        self.smap = SemanticMap() if source.poses else None
        return len(source.names)

    def frame(self, i: int) -> InputResult | None:
        assert self.job is not None and self.pipeline is not None and self.output is not None
        name = self.source.names[i]
        try:
            result = process_and_write(self.pipeline, self.source, name, self.output)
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

    def finish(self) -> InputResult:
        assert self.job is not None and self.output is not None
        unique = unique_by_label = None
        try:
            if self.smap is not None:
                fused = self.smap.fruits()
                unique = len(fused)
                unique_by_label = zero_counts()
                for f in fused:
                    if f.label in unique_by_label:
                        unique_by_label[f.label] += 1
            self.output.finish(fruit=self.fruits)
            self.output.close()
            self.output = None
        except Exception as exc:  # noqa: BLE001
            return self._fail(exc)
        rec = result_record(self.job, "ok", None, self.done, self.fruits, self.by_label, unique, unique_by_label,
                            time.perf_counter() - self.t0)
        self.job = self.source = self.smap = None
        return rec

    def run(self, job: InputJob, on_open: Callable[[int], None] | None = None,
            on_frame: Callable[[], None] | None = None) -> InputResult:
        """All three steps for one input, calling back after the check and after each frame."""
        n = self.open(job)
        if isinstance(n, InputResult):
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
