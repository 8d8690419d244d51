"""The pipeline: the one place that knows the order of the stages.

    Frame -> segment -> classify -> measure -> [map (x4 views) -> pick -> grasp]

:class:`Pipeline` runs the per-view part (segmentation, ripeness, measurement);
the map and the decision (``p2ag.mapping``, ``p2ag.decision``) consume its observations.
:func:`run_frames` is ``p2ag run`` (a frame folder or a ROS bag: :func:`run_frame_folder`, :class:`p2ag.io.rosbag.BagFrames`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Protocol, Sequence, TypedDict

import numpy as np

from p2ag.errors import InputError
from p2ag.geometry.measure import measure
from p2ag.io.run_output import RunOutput, SinkFactory
from p2ag.io.source import FrameSource
from p2ag.jsontypes import JsonObject, JsonValue
from p2ag.segmentation import make_segmenter
from p2ag.segmentation.base import Segmenter
from p2ag.types import Frame, FruitObservation, Instances

if TYPE_CHECKING:
    from typing_extensions import Unpack


class Classifier(Protocol):
    """The ripeness classifier seam (:class:`p2ag.classification.RipenessClassifier`): one label of
    :data:`p2ag.LABELS` per instance, and an (N, 4) array of probabilities in that order."""

    def predict(self, rgb: np.ndarray, instances: Instances) -> tuple[list[str], np.ndarray]: ...


class RunOptions(TypedDict, total=False):
    """The options of :func:`run_frames` that :func:`run_frame_folder` and :func:`run_command` pass on."""

    segmenter: str
    model_path: Path | None
    classifier_path: Path | None
    classify: bool
    threads: int
    overlays: bool
    log: Callable[[str], None] | None


@dataclass
class FrameResult:
    """What the per-view pipeline found in one frame."""

    frame: Frame
    instances: Instances
    observations: list[FruitObservation]
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> JsonObject:
        """The public per-frame record of ``p2ag run`` (see docs/FORMATS.md)."""
        return {"frame": self.frame.name, "fruits": [o.to_json() for o in self.observations]}


def resolve_segmenter_name(name: str, model_path: Path | None = None) -> str:
    """``auto`` is yolact for a given model file, else the shipped int8 YOLACT (``yolact-int8``: faster
    than the float file for the same Laboro val AP50, docs/RESULTS.md), else the shipped float one, else
    classical."""
    if name != "auto":
        return name
    from p2ag.segmentation.yolact.runtime import DEFAULT_INT8_MODEL, DEFAULT_MODEL

    if model_path is not None:
        return "yolact"
    if DEFAULT_INT8_MODEL.is_file():
        return "yolact-int8"
    return "yolact" if DEFAULT_MODEL.is_file() else "classical"


def load_classifier(path: Path | None = None) -> Classifier | None:
    """The ripeness classifier (shipped default when ``path`` is None); None if none is available yet."""
    try:
        from p2ag.classification import RipenessClassifier  # type: ignore[attr-defined]
    except ImportError:
        if path is not None:
            raise InputError("ripeness classification is not available in this build", path) from None
        return None
    if path is None:
        from p2ag.classification.model import DEFAULT_MODEL

        if not DEFAULT_MODEL.is_file():
            return None  # not shipped in this build; a shipped file that fails to load is an error
        return RipenessClassifier.load(None)
    return RipenessClassifier.load(path)


class Pipeline:
    """Segment, classify and measure one view."""

    def __init__(self, segmenter: Segmenter, classifier: Classifier | None = None):
        self.segmenter = segmenter
        self.classifier = classifier

    @classmethod
    def default(cls, segmenter: str = "auto", model_path: Path | None = None, classifier_path: Path | None = None,
                classify: bool = True, threads: int = 2, class_scores: bool = False,
                purple_balance: bool = True) -> "Pipeline":
        """``class_scores``: YOLACT detections keep their class probability as their score (no mask
        re-scoring), the scores the map's and the pick gate's thresholds were tuned on (``p2ag plan``
        and the simulated robot). ``purple_balance``: YOLACT's input is corrected under purple LED light."""
        seg = make_segmenter(resolve_segmenter_name(segmenter, model_path), model_path=model_path, threads=threads,
                             class_scores=class_scores, purple_balance=purple_balance)
        clf = load_classifier(classifier_path) if classify else None
        return cls(seg, clf)

    @property
    def description(self) -> str:
        """``pipeline (Segmenter name + Classifier)``: what perceives, in words (the name tells the
        shipped float YOLACT from its int8 copy)."""
        clf = type(self.classifier).__name__ if self.classifier is not None else "none"
        return f"pipeline ({type(self.segmenter).__name__} {self.segmenter.name} + {clf})"

    def process(self, frame: Frame, view: str | None = None, keep_masks: bool = False) -> FrameResult:
        one_blas_thread()
        return self._process(frame, view, keep_masks)

    def _process(self, frame: Frame, view: str | None, keep_masks: bool) -> FrameResult:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        instances = self.segmenter.segment(frame.rgb).non_empty()  # no area-0 fruit (NaN centroids)
        t1 = time.perf_counter()
        timings["segmentation"] = t1 - t0
        labels: list[str] | None = None
        probs: np.ndarray | None = None
        if self.classifier is not None and len(instances):
            labels, probs = self.classifier.predict(frame.rgb, instances)
        t2 = time.perf_counter()
        timings["classification"] = t2 - t1
        observations = measure(instances, frame.depth_m, frame.camera, frame.T_base_cam, view=view or frame.name, keep_masks=keep_masks)
        if labels is not None and probs is not None:
            from p2ag import LABELS
            from p2ag.classification.features import coloured_pixels, dark_skin_share

            for obs in observations:
                obs.label = labels[obs.id]
                obs.label_probs = {lab: float(p) for lab, p in zip(LABELS, probs[obs.id])}
                px = coloured_pixels(frame.rgb, instances.masks[obs.id], obs.bbox_xyxy)
                if px is not None:
                    obs.coloured_px_share, obs.colour_sample = px
                    obs.dark_px_share = dark_skin_share(obs.colour_sample)
        timings["measurement"] = time.perf_counter() - t2
        return FrameResult(frame, instances, observations, timings)


_BLAS_CONTROLLER = None


def one_blas_thread() -> None:
    """Every frame runs numpy's BLAS (OpenBLAS) on one thread, and it stays so after the frame: a
    threaded product (the segmenter's mask assembly, ``proto @ coef.T``) leaves OpenBLAS's worker
    threads busy-waiting for the next one for a while after it returns, and on a machine of few cores
    they burn the CPU that the stages after it (classification, measurement, map fusion) need
    (docs/RESULTS.md, "Cycle time: faster classification and fusion"). Limiting only around each frame
    and restoring the threads after it is not enough: giving OpenBLAS its threads back restarts the
    spinning. Set again at every frame (about 10 us, nothing when it is already one), so other code
    that gave BLAS more threads in between (``threadpool_limits``) does not undo it. The products give
    the same numbers on one thread (OpenBLAS splits the rows among its threads, not the sums)."""
    global _BLAS_CONTROLLER
    if _BLAS_CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _BLAS_CONTROLLER = ThreadpoolController()  # the BLAS libraries loaded by now: numpy's among them
    _BLAS_CONTROLLER.limit(limits=1, user_api="blas")  # not restored (see above)


def write_result(output: RunOutput, name: str, result: FrameResult, extras: Mapping[str, JsonValue] | None = None) -> None:
    """One frame's results through the one writer (``NAME.json``, ``NAME_overlay.png``, the sinks):
    the same for ``p2ag run``, ``p2ag plan`` and every input of ``p2ag batch``."""
    output.write_frame(name, result.to_json(), result.frame, result.observations, result.instances.masks, extras)


def process_and_write(pipeline: Pipeline, source: FrameSource, name: str, output: RunOutput) -> FrameResult:
    """One frame of ``p2ag run`` (and of each ``p2ag batch`` input): load it from ``source``, run the
    pipeline, write its results (:func:`write_result`, with the source's ``extras``)."""
    frame = source.load(name)
    result = pipeline.process(frame, view=name)
    write_result(output, name, result, source.extras(name))
    return result


@dataclass
class RunSummary:
    """What ``p2ag run`` did: counts only (results are written and dropped frame by frame)."""

    frames: int
    fruit: int
    segmenter: str
    out_dir: Path


def run_frame_folder(frames_dir: Path, out_dir: Path, allow_corrupt_jpeg: bool = False, sinks: Sequence[SinkFactory] = (),
                     **options: Unpack[RunOptions]) -> RunSummary:
    """``p2ag run --frames``: every frame of a folder through the pipeline; ``options`` as :func:`run_frames`."""
    from p2ag.io.frames import FrameFolder

    return run_frames(FrameFolder.open(frames_dir, allow_corrupt_jpeg=allow_corrupt_jpeg), out_dir, input_path=frames_dir,
                      sinks=sinks, **options)


def run_frames(
    source: FrameSource,
    out_dir: Path,
    segmenter: str = "auto",
    model_path: Path | None = None,
    classifier_path: Path | None = None,
    classify: bool = True,
    threads: int = 2,
    overlays: bool = True,
    log: Callable[[str], None] | None = None,
    sinks: Sequence[SinkFactory] = (),
    input_path: Path | None = None,
) -> RunSummary:
    """``p2ag run``: every frame of a source through the pipeline, one JSON (+ overlay) per frame.

    ``source`` is a :class:`p2ag.io.source.FrameSource` (a :class:`p2ag.io.frames.FrameFolder`, a
    :class:`p2ag.io.rosbag.BagFrames`); ``extras(name)`` is merged into the frame's JSON record.
    ``sinks`` are factories, called once the input is checked and the folder locked, of
    :class:`p2ag.io.run_output.FrameSink` writers (e.g. ``--out-bag``, ``--rerun``) that get every
    frame and are closed at the end (aborted on failure). Every frame is written by
    :func:`process_and_write`, the same code ``p2ag plan`` and ``p2ag batch`` write through.

    The whole source is checked before anything is written, so bad input leaves no output. The
    output folder is locked for the run, and an error or interruption removes what the run wrote
    (:class:`p2ag.io.run_output.RunOutput`); ``input_path`` (the input folder or bag) may not
    contain it. Memory is flat in the number of frames: each frame's result is written and dropped.
    """
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from p2ag.io.run_output import RunOutput

    console = Console(stderr=True)
    say = log or (lambda m: console.print(m, highlight=False, markup=False))
    suffixes = (".json", "_overlay.png") if overlays else (".json",)
    RunOutput(out_dir, input_path, source.names, suffixes)  # cheap output checks before the long input check
    source.check_all()
    pipeline = Pipeline.default(segmenter, model_path, classifier_path, classify, threads)
    for note in source.notes():
        say(f"note: {note}")
    if classify and pipeline.classifier is None:
        say("note: no ripeness classifier available: fruits are not labelled")
    n_frames = n_fruit = 0
    meta = {"input": str(input_path) if input_path is not None else None, "segmenter": pipeline.segmenter.name}
    with RunOutput(out_dir, input_path, source.names, suffixes, meta, sinks=sinks) as output, \
            Progress(TextColumn("[bold]p2ag run[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                     TimeElapsedColumn(), console=console, transient=True, disable=not console.is_terminal) as progress:
        task = progress.add_task("", total=len(source.names))
        for name in source.names:
            progress.update(task, description=escape(name))
            result = process_and_write(pipeline, source, name, output)
            n_frames += 1
            n_fruit += len(result.observations)
            del result
            progress.advance(task)
        output.finish(fruit=n_fruit)
    say(f"{n_frames} frame(s), {n_fruit} fruit, segmenter {pipeline.segmenter.name}: results in {out_dir}")
    return RunSummary(n_frames, n_fruit, pipeline.segmenter.name, out_dir)


