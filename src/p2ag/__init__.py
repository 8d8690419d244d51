"""p2ag: perception pipeline for robotic harvesting of tomatoes.

The pipeline's order lives in :mod:`p2ag.pipeline`; the data passed between stages in
:mod:`p2ag.types`.
"""

__version__ = "0.1.0"

LABELS: tuple[str, ...] = ("ripe", "half_ripe", "unripe", "rotten")
"""The four ripeness classes, in the order used by every model and JSON file."""
