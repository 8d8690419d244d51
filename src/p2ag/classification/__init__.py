"""Ripeness classification: a small classical model on each fruit's downsized crop.

Public API (used by :mod:`p2ag.pipeline`)::

    from p2ag.classification import RipenessClassifier
    clf = RipenessClassifier.load(path)          # None -> the shipped default src/p2ag/models/ripeness_lr.npz
    labels, probs = clf.predict(rgb, instances)  # list[str] from p2ag.LABELS, float (N, 4)
    clf.name                                     # e.g. "lr-raw16"

Modules: :mod:`.features` (crops and feature sets), :mod:`.model` (numpy inference, the .npz
format), :mod:`.train` (scikit-learn fits), :mod:`.data` (crops from COCO files),
:mod:`.evaluate` (accuracy, macro-F1, confusion, timing).
"""

from p2ag.classification.model import DEFAULT_MODEL, RipenessClassifier, shipped_model_path

__all__ = ["RipenessClassifier", "DEFAULT_MODEL", "shipped_model_path"]
