"""``p2ag train pick``: survey simulated plants and fit the pick models (:mod:`p2ag.decision.train`
on the rows of :mod:`p2ag.sim.survey`); ``p2ag train segmenter``: parse the dataset specs and train
YOLACT (:mod:`p2ag.segmentation.yolact.train`, imported only then: it needs torch)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from p2ag.decision.train import fit_models, model_card, write_models
from p2ag.choices import LABELS
from p2ag.errors import InputError
from p2ag.io.atomic import atomic_path
from p2ag.sim.config import sim_pipeline
from p2ag.sim.perception import perception_description
from p2ag.sim.survey import collect_rows


# crowded plants are surveyed as the harvest looks at them: the four views, then planned ones (budget 8)
SURVEY_VIEWS = {"dense": ("nbv", 8)}


def run_train_pick(plants: int, seed: int, out_dir: Path, perception: str | Sequence[str] = "gt",
                   depth_modes: Sequence[str] = ("ideal", "stereo"), foliage: Sequence[str] = ("normal",)) -> dict[str, Any]:
    """``p2ag train pick``: survey ``plants`` simulated plants, fit both models, write them
    (``pick_paper.json``, ``pick_extended.json``) and ``pick_MODEL_CARD.md`` into ``out_dir``.
    ``perception``: ``"gt"``, ``"pipeline"`` or several of them, taking turns across plants;
    ``foliage``: one or more levels, taking turns after a full round of perceptions and depth modes
    (``dense`` plants are surveyed with NBV views, :data:`SURVEY_VIEWS`)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if plants < 4:
        raise InputError(f"--plants must be at least 4, got {plants}")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--out must be a folder", out_dir)
    kinds = [perception] if isinstance(perception, str) else list(perception)
    pipe = sim_pipeline() if "pipeline" in kinds else None
    description = " and ".join(perception_description(k, pipe) for k in kinds)
    seeds = list(range(seed, seed + plants))
    with Progress(TextColumn("surveying plants"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants)
        rows = collect_rows(seeds, kinds, depth_modes, progress=lambda k: prog.update(task, completed=k), pipeline=pipe,
                            foliage=foliage, views_by_foliage=SURVEY_VIEWS)
    meta = {"perception": description, "plants": plants, "seeds": [seeds[0], seeds[-1]], "depth_modes": list(depth_modes),
            "foliage": list(foliage)}
    paper, extended, report = fit_models(rows, seed=seed, metadata=meta)
    write_models(paper, extended, report, out_dir)
    with atomic_path(out_dir / "pick_MODEL_CARD.md") as tmp:
        tmp.write_text(model_card(report, description, seeds, depth_modes, n_perceptions=len(kinds), foliage=foliage,
                                  survey_views=SURVEY_VIEWS))
    return report


def run_train_segmenter(train_specs: list[str], val_spec: str | None, *, classes: str = "tomato", colour_aug: str = "strong",
                  scale_aug: str = "strong", copy_paste: float = 0.5, **kw: Any) -> Path:
    """``p2ag train segmenter``: parse the dataset specs (``...*N`` repeats a set) and train."""
    from p2ag.segmentation.yolact.data import parse_spec
    from p2ag.segmentation.yolact.train import AugmentOptions, TrainOptions, train

    specs, repeat = [], []
    for t in train_specs:
        rep = 1
        if "*" in t:
            t, _, r = t.rpartition("*")
            if not r.isdigit() or int(r) < 1:
                raise InputError(f"--train repeat must be a positive whole number, got '*{r}'")
            rep = int(r)
        specs.append(parse_spec(t))
        repeat.append(rep)
    if classes == "tomato":
        names = ["tomato"]
    elif classes == "ripeness":
        names = list(LABELS)
    else:
        raise InputError(f"--classes must be 'tomato' or 'ripeness', got '{classes}'")
    # ripeness classes are colours: keep the hue jitter as small as the basic augmentation's
    augment = AugmentOptions(colour=colour_aug, scale=scale_aug, copy_paste=copy_paste,
                             hue_deg=10.0 if len(names) == 1 else 5.0)
    opt = TrainOptions(train=specs, val=parse_spec(val_spec) if val_spec else None, classes=names, repeat=repeat,
                       augment=augment, **kw)
    return train(opt)
