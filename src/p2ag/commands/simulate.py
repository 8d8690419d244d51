"""``p2ag simulate``: rendered procedural plants as a frame folder with ground truth, a ROS 2 bag,
or both (:mod:`p2ag.sim.dataset`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from p2ag.errors import InputError
from p2ag.sim.dataset import DatasetSummary, write_dataset, write_dataset_bag


def run_simulate(out: Path | None, bag: Path | None, plants: int, seed: int, **options: Any) -> DatasetSummary:
    """A frame folder ``out``, a bag ``bag`` or both; ``options`` as :func:`~p2ag.sim.dataset.write_dataset`."""
    if out is None and bag is None:
        raise InputError("give --out DIR (a frame folder), --bag DIR (a ROS 2 bag) or both")
    if bag is not None:
        return write_dataset_bag(bag, plants, seed, out=out, **options)
    return write_dataset(out, plants, seed, **options)
