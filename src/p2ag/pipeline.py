"""The pipeline: the one place that knows the order of the stages.

    Frame -> segment -> classify -> measure -> [map (x4 views) -> pick -> grasp]

:class:`Pipeline` runs the per-view part (segmentation, ripeness, measurement);
the map and the decision (``p2ag.mapping``, ``p2ag.decision``) consume its observations.
:func:`run_frame_folder` is ``p2ag run``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from p2ag.errors import InputError
from p2ag.geometry.measure import measure
from p2ag.segmentation import make_segmenter
from p2ag.segmentation.base import Segmenter
from p2ag.types import Frame, FruitObservation, Instances


@dataclass
class FrameResult:
    """What the per-view pipeline found in one frame."""

    frame: Frame
    instances: Instances
    observations: list[FruitObservation]
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The public per-frame record of ``p2ag run`` (see docs/FORMATS.md)."""
        return {"frame": self.frame.name, "fruits": [o.to_json() for o in self.observations]}


def resolve_segmenter_name(name: str, model_path: Path | None = None) -> str:
    """``auto`` is yolact when a model is given or the shipped one exists, else classical."""
    if name != "auto":
        return name
    from p2ag.segmentation.yolact.runtime import DEFAULT_MODEL

    return "yolact" if model_path is not None or DEFAULT_MODEL.is_file() else "classical"


def load_classifier(path: Path | None = None) -> Any | None:
    """The ripeness classifier (shipped default when ``path`` is None); None if none is available yet."""
    try:
        from p2ag.classification import RipenessClassifier  # type: ignore[attr-defined]
    except ImportError:
        if path is not None:
            raise InputError("ripeness classification is not available in this build", path) from None
        return None
    if path is None:
        try:
            return RipenessClassifier.load(None)
        except (InputError, FileNotFoundError, OSError):
            return None
    return RipenessClassifier.load(path)


class Pipeline:
    """Segment, classify and measure one view."""

    def __init__(self, segmenter: Segmenter, classifier: Any | None = None):
        self.segmenter = segmenter
        self.classifier = classifier

    @classmethod
    def default(cls, segmenter: str = "auto", model_path: Path | None = None, classifier_path: Path | None = None,
                classify: bool = True, threads: int = 2) -> "Pipeline":
        seg = make_segmenter(resolve_segmenter_name(segmenter, model_path), model_path=model_path, threads=threads)
        clf = load_classifier(classifier_path) if classify else None
        return cls(seg, clf)

    def process(self, frame: Frame, view: str | None = None, keep_masks: bool = False) -> FrameResult:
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

            for obs in observations:
                obs.label = labels[obs.id]
                obs.label_probs = {lab: float(p) for lab, p in zip(LABELS, probs[obs.id])}
        timings["measurement"] = time.perf_counter() - t2
        return FrameResult(frame, instances, observations, timings)


@dataclass
class RunSummary:
    """What ``p2ag run`` did: counts only (results are written and dropped frame by frame)."""

    frames: int
    fruit: int
    segmenter: str
    out_dir: Path


def run_frame_folder(
    frames_dir: Path,
    out_dir: Path,
    segmenter: str = "auto",
    model_path: Path | None = None,
    classifier_path: Path | None = None,
    classify: bool = True,
    threads: int = 2,
    overlays: bool = True,
    log: Callable[[str], None] | None = None,
    allow_corrupt_jpeg: bool = False,
) -> RunSummary:
    """``p2ag run``: every frame of a folder through the pipeline, one JSON (+ overlay) per frame.

    The whole folder is checked before anything is written, so bad input leaves no output. The
    output folder is locked for the run, and an error or interruption removes what the run wrote
    (:class:`p2ag.io.run_output.RunOutput`). Memory is flat in the number of frames: each
    frame's result is written and dropped.
    """
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from p2ag.io.frames import FrameFolder
    from p2ag.io.overlay import draw_overlay
    from p2ag.io.run_output import RunOutput

    console = Console(stderr=True)
    say = log or (lambda m: console.print(m, highlight=False, markup=False))
    folder = FrameFolder.open(frames_dir, allow_corrupt_jpeg=allow_corrupt_jpeg)
    suffixes = (".json", "_overlay.png") if overlays else (".json",)
    RunOutput(out_dir, frames_dir, folder.names, suffixes)  # cheap output checks before the long input check
    folder.check_all()
    pipeline = Pipeline.default(segmenter, model_path, classifier_path, classify, threads)
    if not folder.has_depth:
        say(f"note: {frames_dir} has no depth/ folder: 3D fields (depth_m, xyz_*, width_m) will be null")
    elif not folder.poses:
        say(f"note: {frames_dir / 'camera.json'} has no T_base_cam poses: xyz_base_m will be null")
    if classify and pipeline.classifier is None:
        say("note: no ripeness classifier available: fruits are not labelled")
    n_frames = n_fruit = 0
    meta = {"input": str(frames_dir), "segmenter": pipeline.segmenter.name}
    with RunOutput(out_dir, frames_dir, folder.names, suffixes, meta) as output, \
            Progress(TextColumn("[bold]p2ag run[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                     TimeElapsedColumn(), console=console, transient=True, disable=not console.is_terminal) as progress:
        task = progress.add_task("", total=len(folder.names))
        for name in folder.names:
            progress.update(task, description=escape(name))
            frame = folder.load(name)
            result = pipeline.process(frame, view=name)
            output.write_json(f"{name}.json", result.to_json())
            if overlays:
                output.write_image(f"{name}_overlay.png", draw_overlay(frame.rgb, result.observations, result.instances.masks))
            n_frames += 1
            n_fruit += len(result.observations)
            del frame, result
            progress.advance(task)
        output.finish(fruit=n_fruit)
    say(f"{n_frames} frame(s), {n_fruit} fruit, segmenter {pipeline.segmenter.name}: results in {out_dir}")
    return RunSummary(n_frames, n_fruit, pipeline.segmenter.name, out_dir)
