"""``p2ag run`` on a stream: a RealSense camera (``--realsense``) or its recording (``--realsense-file``).

A stream differs from a folder or a bag in three ways:

- frames are processed as they arrive, and while p2ag is behind the waiting ones are dropped
  (counted: ``run.json`` says ``received``, ``processed`` and ``dropped``);
- it ends when the recording ends, after ``--max-frames N`` or ``--duration S``, or on Ctrl-C /
  SIGTERM, each a normal end: the output folder is complete (``"status": "complete"``, with
  ``"ended"`` saying why);
- a camera that fails part-way (unplugged) keeps what was written, ``run.json`` says
  ``"incomplete"`` with the error, and the command exits 2 with that one line.

Outputs per frame are those of ``p2ag run`` (:func:`p2ag.pipeline.write_result`): ``NAME.json``
(with ``stamp_ns``, ``frame_id``, ``frame_number``), ``NAME_overlay.png`` and the sinks.
"""

from __future__ import annotations

import math
import sys
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from p2ag.errors import InputError
from p2ag.pipeline import Pipeline, write_result


@dataclass
class StreamSummary:
    received: int
    processed: int
    dropped: int
    fruit: int
    seconds: float
    ended: str
    out_dir: Path

    @property
    def fps(self) -> float:
        return self.processed / self.seconds if self.seconds > 0 else 0.0


@contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold Ctrl-C / SIGTERM while one frame's files are written, then raise KeyboardInterrupt,
    so that an interrupted stream never leaves a frame half-written (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda s, f: caught.append(s)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if caught:
        raise KeyboardInterrupt


def warm_up(pipeline: Pipeline, camera: Any) -> None:
    """One segmentation of a blank image of the stream's size, so that the first real frame does not
    pay for the model's first run (ONNX Runtime allocates and tunes on it) and fall behind the stream."""
    import numpy as np

    try:
        pipeline.segmenter.segment(np.zeros((int(camera.height), int(camera.width), 3), np.uint8))
    except Exception:  # noqa: BLE001 - a warm-up that fails changes nothing; the real frames will say why
        pass


def check_stream_options(max_frames: int | None, duration_s: float | None) -> None:
    if max_frames is not None and max_frames < 1:
        raise InputError(f"must be at least 1, got {max_frames}", option="max_frames")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"must be a positive number of seconds, got {duration_s}", option="duration_s")


def run_stream(source: Any, out_dir: Path, *, max_frames: int | None = None, duration_s: float | None = None,
               segmenter: str = "auto", model_path: Path | None = None, classifier_path: Path | None = None,
               classify: bool = True, threads: int = 2, overlays: bool = True, sinks: Sequence[Callable[[], Any]] = (),
               input_path: Path | None = None, log: Callable[[str], None] | None = None) -> StreamSummary:
    """Run the per-view pipeline on every frame a stream ``source`` yields (``source.frames(max_frames,
    duration_s)`` of ``(Frame, extras)``, ``source.counts``, ``source.notes()``, ``source.close()``)."""
    from p2ag.io.run_output import RunOutput

    say = log or (lambda m: sys.stderr.write(m + "\n"))
    check_stream_options(max_frames, duration_s)
    suffixes = (".json", "_overlay.png") if overlays else (".json",)
    try:
        RunOutput(out_dir, input_path, [], suffixes)  # cheap output checks before the model loads
        pipeline = Pipeline.default(segmenter, model_path, classifier_path, classify, threads)
        warm_up(pipeline, source.camera)
        for note in source.notes():
            say(f"note: {note}")
        meta = {"input": source.name, "segmenter": pipeline.segmenter.name, "source": "realsense"}
        n_fruit, ended, failure = 0, "end of recording", None
        t0 = None  # the first frame's arrival: the stream's clock
        with RunOutput(out_dir, input_path, [], suffixes, meta, sinks=sinks) as output:
            frames = source.frames(max_frames, duration_s)
            try:
                for frame, extras in frames:
                    t0 = time.monotonic() if t0 is None else t0
                    result = pipeline.process(frame, view=frame.name)
                    with deferred_interrupts():
                        write_result(output, frame.name, result, extras)
                        source.counts.processed += 1
                        n_fruit += len(result.observations)
                else:
                    if max_frames is not None and source.counts.processed >= max_frames:
                        ended = "max frames"
                    elif duration_s is not None and t0 is not None and time.monotonic() - t0 >= duration_s:
                        ended = "duration"
                    elif source.live:
                        ended = "camera stopped"
            except KeyboardInterrupt:
                ended = "interrupted"
            except InputError as exc:  # the camera failed part-way: keep what was written
                failure = exc
            seconds = time.monotonic() - t0 if t0 is not None else 0.0
            with deferred_interrupts():
                counts = source.counts.to_json()
                summary = dict(frames=counts["processed"], fruit=n_fruit, **counts, seconds=round(seconds, 3),
                               fps=round(counts["processed"] / seconds, 2) if seconds > 0 else 0.0)
                if failure is not None:
                    output.keep_incomplete(error=" ".join(str(failure).split())[:300], **summary)
                else:
                    output.finish(ended=ended, **summary)
    finally:
        source.close()
    if failure is not None:
        raise failure
    c = source.counts
    say(f"{c.processed} frame(s) processed of {c.received} received ({c.dropped} dropped, {c.processed / seconds if seconds else 0:.1f} "
        f"frames/s), {n_fruit} fruit, segmenter {pipeline.segmenter.name}, ended: {ended}: results in {out_dir}")
    return StreamSummary(c.received, c.processed, c.dropped, n_fruit, seconds, ended, out_dir)


