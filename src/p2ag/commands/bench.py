"""``p2ag bench``: the perception cycle timed per stage on saved simulated frames
(:mod:`p2ag.evaluation.cycle_timing`), the report written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from p2ag.evaluation.cycle_timing import time_cycles
from p2ag.io.atomic import write_json


def run_bench(out: Path, plants: int, repeats: int, seed: int, depth_mode: str, threads: int = 2,
              foliage: str = "normal", viewpoints: str = "quarter-sphere", max_views: int | None = None) -> dict[str, Any]:
    """``p2ag bench``: :func:`~p2ag.evaluation.cycle_timing.time_cycles`, written to ``out``."""
    rep = time_cycles(plants, repeats, seed, depth_mode, threads, foliage=foliage, viewpoints=viewpoints, max_views=max_views)
    write_json(Path(out), rep)
    return rep
