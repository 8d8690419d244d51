"""The work behind ``p2ag train classifier`` and ``p2ag eval classification``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence

from p2ag.classification.data import SPLITS, CropSet, Source, load_crops
from p2ag.classification.features import FEATURE_SETS
from p2ag.classification.model import KINDS
from p2ag.colour import WHITE_BALANCES
from p2ag.errors import InputError
from p2ag.io.coco import load_class_map


def _progress(label: str):
    """A rich progress callback (to stderr) for long crop extraction, or None when not a terminal."""
    if not sys.stderr.isatty():
        return None, None
    from rich.markup import escape
    from rich.progress import Progress

    prog = Progress(transient=True)
    task = prog.add_task(escape(label), total=None)  # the label names a file: no markup

    def cb(done: int, total: int) -> None:
        prog.update(task, completed=done, total=total)

    return prog, cb


def gather(sources: Sequence[Source], feature_sets: Sequence[str], split: str, class_map_path: Path | None, ok_ng: bool,
           transform=None, white_balance: str = "none", copies: int = 0, seed: int = 0,  # noqa: ANN001
           narrow_band_share: float = 0.0) -> CropSet:
    cmap = load_class_map(class_map_path)
    sets = []
    for src in sources:
        prog, cb = _progress(f"crops from {src.annotations.name}")
        if prog is not None:
            prog.start()
        try:
            sets.append(load_crops(src, feature_sets, split=split, class_map=cmap, ok_ng=ok_ng, progress=cb, transform=transform,
                                   white_balance=white_balance, illuminant_copies=copies, seed=seed,
                                   narrow_band_share=narrow_band_share))
        finally:
            if prog is not None:
                prog.stop()
    return CropSet.concat(sets)


def run_train_classifier(
    data: Sequence[str],
    data_whole: Sequence[str],
    out: Path,
    kind: str = "lr",
    feature_set: str = "colour_texture",
    split: str = "train",
    class_map: Path | None = None,
    ok_ng: bool = False,
    seed: int = 0,
    C: float | None = None,
    k: int | None = None,
    two_stage: bool = False,
    white_balance: str = "none",
    illuminant_copies: int = 0,
    calibrate: Sequence[str] = (),
    init: Path | None = None,
    strength: float | None = None,
    narrow_band_share: float = 0.0,
    clip_quantile: float | None = None,
) -> dict[str, Any]:
    """Train one model and write it to ``out`` (.npz); returns a summary.

    With ``calibrate`` (COCO_JSON:IMAGE_DIR of a user's own labelled crops, every photo used) the
    LR model ``init`` (None: the shipped default) is adapted to those crops instead
    (:func:`p2ag.classification.train.calibrate`; ``strength`` None: chosen by leave-one-photo-out
    cross-validation, :func:`p2ag.classification.train.choose_strength`)."""
    if calibrate:
        return _run_calibrate(calibrate, data, data_whole, out, init, strength, class_map, ok_ng)
    if white_balance not in WHITE_BALANCES:
        raise InputError(f"--white-balance must be one of {', '.join(WHITE_BALANCES)}, got {white_balance!r}")
    if illuminant_copies < 0:
        raise InputError(f"--illuminant-copies must be 0 or more, got {illuminant_copies}")
    if not 0.0 <= narrow_band_share <= 1.0:
        raise InputError(f"--narrow-band-share must be between 0 and 1, got {narrow_band_share}")
    if clip_quantile is not None and not 0.0 <= clip_quantile < 0.5:
        raise InputError(f"--clip-quantile must be at least 0 and below 0.5, got {clip_quantile}")
    if kind not in KINDS:
        raise InputError(f"--model must be one of {', '.join(KINDS)}, got {kind!r}")
    if feature_set not in FEATURE_SETS:
        raise InputError(f"--features must be one of {', '.join(FEATURE_SETS)}, got {feature_set!r}")
    if split not in SPLITS:
        raise InputError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    if Path(out).suffix != ".npz":
        raise InputError("the model file must end in .npz", out)
    sources = [Source.parse(s) for s in data] + [Source.parse(s, whole=True) for s in data_whole]
    if not sources:
        raise InputError("give at least one --data COCO_JSON:IMAGE_DIR")
    crops = gather(sources, [feature_set], split, class_map, ok_ng, white_balance=white_balance, copies=illuminant_copies, seed=seed,
                   narrow_band_share=narrow_band_share)
    if len(crops) == 0:
        raise InputError("no training crops: no annotation maps to a ripeness label on this split")
    from p2ag.classification.train import fit_classifier

    opts: dict[str, Any] = {}
    if C is not None:
        opts["C"] = C
    if k is not None:
        opts["k"] = k
    meta = {"sources": crops.sources, "split": split, "class_map": str(class_map) if class_map else None, "ok_ng": ok_ng,
            "licences": sorted({s["licence"] or "unknown" for s in crops.sources}), "illuminant_copies": illuminant_copies,
            "narrow_band_share": narrow_band_share}
    clf = fit_classifier(kind, crops.features[feature_set], crops.y, feature_set, damage_only=crops.damage_only,
                         two_stage=two_stage, seed=seed, meta=meta, white_balance=white_balance, clip_quantile=clip_quantile,
                         **opts)
    nbytes = clf.save(out)
    return {"name": clf.name, "crops": len(crops), "counts": crops.counts(), "bytes": nbytes, "out": str(out)}


def _run_calibrate(calibrate: Sequence[str], data: Sequence[str], data_whole: Sequence[str], out: Path, init: Path | None,
                   strength: float | None, class_map: Path | None, ok_ng: bool) -> dict[str, Any]:
    """``p2ag train classifier --calibrate``: adapt an LR model to a user's own crops; the report
    holds the leave-one-photo-out scores (``cv``) of the chosen strength."""
    import numpy as np

    from p2ag import LABELS
    from p2ag.classification.evaluate import metrics
    from p2ag.classification.model import RipenessClassifier
    from p2ag.classification.train import calibrate as fit_calibration, choose_strength, cross_validate

    if data or data_whole:
        raise InputError("--calibrate adapts an existing model (--init, default the shipped LR); leave out --data/--data-whole")
    if Path(out).suffix != ".npz":
        raise InputError("the model file must end in .npz", out)
    if strength is not None and not strength > 0:
        raise InputError(f"--calibrate-strength must be positive, got {strength}")
    base = RipenessClassifier.load(init)
    if base.kind != "lr":
        raise InputError(f"--calibrate adapts an LR model; this one is {base.kind}", base.path)
    sources = [Source.parse(s, whole=True) for s in calibrate]
    crops = gather(sources, [base.feature_set], "all", class_map, ok_ng, white_balance=base.white_balance)
    if len(crops) == 0:
        raise InputError("no calibration crops: no annotation maps to a ripeness label")
    X, y = crops.features[base.feature_set], crops.y
    photos = np.array([f"{i}/{g}" for i, g in zip(crops.source_ids, crops.groups)])  # one group per photo
    if strength is None:
        chosen, scores = choose_strength(base, X, y, photos)
    else:
        chosen, scores = float(strength), None
    cv_pred = cross_validate(base, X, y, photos, (chosen,))[chosen]
    cv_true = y if base.gate is None else y[y != LABELS.index("rotten")]
    cv = metrics(cv_true, cv_pred)
    meta = {"sources": crops.sources, "licences": sorted({s["licence"] or "unknown" for s in crops.sources}),
            "base_model": str(base.path), "strength_chosen_by": "cross-validation" if strength is None else "user",
            "cv_strength_scores": scores, "cv_accuracy": cv["accuracy"]}
    clf = fit_calibration(base, X, y, strength=chosen, meta=meta)
    nbytes = clf.save(out)
    return {"name": clf.name, "crops": len(crops), "counts": crops.counts(), "bytes": nbytes, "out": str(out),
            "calibrated_from": str(base.path), "photos": int(np.unique(photos).size), "strength": chosen,
            "strength_scores": scores, "classes": list(clf.labels), "cv": cv}


def calibration_report(rep: dict[str, Any]) -> str:
    """The per-class report that ``p2ag train classifier --calibrate`` prints."""
    from p2ag import LABELS

    cv = rep["cv"]
    present = [lab for lab in LABELS if cv["per_class"][lab]["support"]]
    cols = [lab for lab in LABELS if lab in rep["classes"]]
    how = ("chosen by leave-one-photo-out cross-validation: " + ", ".join(
        f"{k:g} {v:.3f}" for k, v in rep["strength_scores"].items()) + " (class-balanced accuracy; the largest strength within"
        " one crop of the best)"
           if rep["strength_scores"] else "set by --calibrate-strength")
    lines = [f"calibrated {rep['calibrated_from']} on {rep['crops']} crops from {rep['photos']} photos {rep['counts']}",
             f"classes of the new model: {', '.join(rep['classes'])}",
             f"strength {rep['strength']:g}, {how}",
             f"leave-one-photo-out check (each photo scored by a model fitted without it): accuracy {cv['accuracy']:.3f}",
             f"{'truth':>10s} {'recall':>7s} {'precision':>9s} {'n':>5s}   predicted: " + " ".join(f"{c:>9s}" for c in cols)]
    for lab in present:
        pc = cv["per_class"][lab]
        row = cv["confusion"][LABELS.index(lab)]
        lines.append(f"{lab:>10s} {pc['recall']:7.3f} {pc['precision']:9.3f} {pc['support']:5d}              "
                     + " ".join(f"{row[LABELS.index(c)]:9d}" for c in cols))
    return "\n".join(lines)


def run_eval_classification(
    images: Path,
    annotations: Path,
    out: Path,
    model: str = "lr",
    split: str = "all",
    class_map: Path | None = None,
    ok_ng: bool = False,
    illuminant: str = "none",
) -> dict[str, Any]:
    """Evaluate shipped or given models on ground-truth crops; writes the JSON report atomically.

    ``illuminant`` names a fixed cast of :data:`p2ag.colour.ILLUMINANTS` applied to every photo first."""
    from p2ag.classification.evaluate import report, resolve_models
    from p2ag.colour import apply_illuminant, illuminant_named
    from p2ag.io.atomic import write_json

    if split not in SPLITS:
        raise InputError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    light = illuminant_named(illuminant)
    models = resolve_models(model)  # bad model files fail before any work
    if not Path(images).is_dir():
        raise InputError("image folder not found", images)
    src = Source(Path(annotations), Path(images))
    cast = None if light.name == "none" else (lambda rgb: apply_illuminant(rgb, light))
    crops = {wb: gather([src], sorted({m.feature_set for m in models.values() if m.white_balance == wb}), split, class_map,
                        ok_ng, transform=cast, white_balance=wb)
             for wb in sorted({m.white_balance for m in models.values()})}  # each model reads crops after its own white balance
    rep = report(models, crops, {"annotations": str(annotations), "images": str(images), "split": split,
                                 "illuminant": light.name})
    write_json(out, rep)
    return rep
