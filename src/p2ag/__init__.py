"""p2ag: perception pipeline for robotic harvesting of tomatoes.

The pipeline's order lives in :mod:`p2ag.pipeline`; the data passed between stages in
:mod:`p2ag.types`.
"""

__version__ = "0.1.0"

from p2ag.choices import LABELS  # noqa: F401 - the four ripeness classes, in the order of every model and JSON file
