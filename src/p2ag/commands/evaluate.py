"""``p2ag eval harvest``: the harvest evaluation (:mod:`p2ag.evaluation.harvest`) with a progress
bar, its options checked before any work, and its report written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from p2ag.decision.pick import resolve_pick_model
from p2ag.errors import InputError
from p2ag.evaluation.harvest import evaluate_harvest
from p2ag.io.atomic import write_json
from p2ag.pipeline import load_classifier


def run_eval_harvest(out: Any, plants: int, seed: int, depth_mode: str, perception: str, pick_model: str = "default",
                     baseline: bool = True, classifier: Path | None = None, threshold: float | None = None,
                     foliage: str = "normal", viewpoints: str = "quarter-sphere", max_views: int | None = None,
                     targeted_looks: bool = True, config_overrides: dict[str, Any] | None = None,
                     model_path: Path | None = None) -> dict[str, Any]:
    """``p2ag eval harvest`` with a progress bar; writes the report atomically to ``out``
    (``config_overrides``: see :func:`p2ag.evaluation.harvest.evaluate_harvest`)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    out = Path(out)
    if out.is_dir():
        raise InputError("--out must be a file name, not a folder", out)
    model = resolve_pick_model(pick_model)  # a bad file fails before any work
    if threshold is not None and not (0.0 <= threshold <= 1.0):
        raise InputError(f"--pick-threshold must be between 0 and 1, got {threshold}")
    if classifier is not None:
        load_classifier(Path(classifier))  # likewise a bad classifier file
    if model_path is not None and perception != "pipeline":
        raise InputError("--model needs --perception pipeline (the ground-truth perception runs no segmenter)")
    with Progress(TextColumn(f"harvesting ({depth_mode} depth)"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants)
        rep = evaluate_harvest(plants, seed, depth_mode, perception, pick_model=model, baseline=baseline,
                               progress=lambda k: prog.update(task, completed=k), classifier=classifier, threshold=threshold,
                               foliage=foliage, viewpoints=viewpoints, max_views=max_views, targeted_looks=targeted_looks,
                               config_overrides=config_overrides, model_path=model_path)
    write_json(out, rep)
    return rep
