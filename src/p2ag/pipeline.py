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
        instances = self.segmenter.segment(frame.rgb)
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


def process_and_write(pipeline: Pipeline, folder: Any, name: str, out_dir: Path, overlays: bool = True) -> FrameResult:
    """One frame of ``p2ag run``: load it from ``folder`` (a FrameFolder or a source like it), run the
    pipeline, write ``out_dir/NAME.json`` (and ``NAME_overlay.png``), each file atomically."""
    from p2ag.io.atomic import write_image, write_json
    from p2ag.io.overlay import draw_overlay

    frame = folder.load(name)
    result = pipeline.process(frame, view=name)
    write_json(out_dir / f"{name}.json", result.to_json())
    if overlays:
        write_image(out_dir / f"{name}_overlay.png", draw_overlay(frame.rgb, result.observations, result.instances.masks))
    return result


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
) -> list[FrameResult]:
    """``p2ag run``: every frame of a folder through the pipeline, one JSON (+ overlay) per frame.

    The whole folder is checked before anything is written, so bad input leaves no output.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from p2ag.io.frames import FrameFolder

    console = Console(stderr=True)
    say = log or (lambda m: console.print(m, highlight=False))
    folder = FrameFolder.open(frames_dir)
    folder.check_all()
    pipeline = Pipeline.default(segmenter, model_path, classifier_path, classify, threads)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("output path exists and is not a folder", out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not folder.has_depth:
        say(f"note: {frames_dir} has no depth/ folder: 3D fields (depth_m, xyz_*, width_m) will be null")
    elif not folder.poses:
        say(f"note: {frames_dir / 'camera.json'} has no T_base_cam poses: xyz_base_m will be null")
    if classify and pipeline.classifier is None:
        say("note: no ripeness classifier available: fruits are not labelled")
    results = []
    with Progress(TextColumn("[bold]p2ag run[/]"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=console, transient=False) as progress:
        task = progress.add_task("", total=len(folder.names))
        for name in folder.names:
            progress.update(task, description=name)
            results.append(process_and_write(pipeline, folder, name, out_dir, overlays))
            progress.advance(task)
    n_fruit = sum(len(r.observations) for r in results)
    say(f"{len(results)} frame(s), {n_fruit} fruit, segmenter {pipeline.segmenter.name}: results in {out_dir}")
    return results
