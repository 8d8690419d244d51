"""Every choice list of p2ag, defined once: the domain modules check against these, and the
command line offers them (``--depth``, ``--perception``, ``--segmenter``, ...).

Nothing here imports anything: this module sits at the bottom of the layers, beside
:mod:`p2ag.types`.
"""

from __future__ import annotations

#: The ripeness labels, in the order of every probability vector and confusion matrix.
LABELS: tuple[str, ...] = ("ripe", "half_ripe", "unripe", "rotten")
#: The simulated camera's depth sensors (:mod:`p2ag.sim.sensors`).
DEPTH_MODES: tuple[str, ...] = ("ideal", "noisy", "stereo")
#: The simulated robot's perceptions: the pipeline, or the renderer's masks and true labels.
PERCEPTIONS: tuple[str, ...] = ("pipeline", "gt")
#: The segmenters :func:`p2ag.segmentation.make_segmenter` builds by name.
SEGMENTERS: tuple[str, ...] = ("yolact", "yolact-int8", "classical")
#: What a command's ``--segmenter`` takes: a segmenter, or ``auto`` (yolact when its model is present).
SEGMENTER_CHOICES: tuple[str, ...] = ("auto", *SEGMENTERS)
#: Where the harvest loop's camera looks from (:mod:`p2ag.harvest.viewpoints`).
VIEWPOINT_SOURCES: tuple[str, ...] = ("quarter-sphere", "sphere8", "random8", "nbv")
#: The poses ``p2ag simulate`` renders (:mod:`p2ag.sim.dataset`).
DATASET_VIEWPOINTS: tuple[str, ...] = ("quarter-sphere", "random")
#: The batch engines (:mod:`p2ag.batch`).
ENGINES: tuple[str, ...] = ("local", "ray")
