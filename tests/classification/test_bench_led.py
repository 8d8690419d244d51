"""benchmarks/bench_led.py: the grower's scores and the red/green error rule on small exact cases, and the
shipped LR is one that the benchmark can compare against (``--before``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from p2ag import LABELS
from p2ag.classification import RipenessClassifier

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
RIPE, HALF, UNRIPE, ROTTEN = (LABELS.index(n) for n in ("ripe", "half_ripe", "unripe", "rotten"))


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("bench_led", BENCH / "bench_led.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.path.remove(str(BENCH))


def test_red_green_wrong_counts_half_ripe_as_red(bench):
    y = np.array([UNRIPE, UNRIPE, UNRIPE, UNRIPE, RIPE, RIPE, RIPE, RIPE])
    pred = np.array([UNRIPE, RIPE, HALF, ROTTEN, RIPE, HALF, UNRIPE, ROTTEN])
    assert bench.red_green_wrong(y, pred).tolist() == [False, True, True, False, False, False, True, False]


def test_grower_scores_small_case(bench):
    y = np.array([UNRIPE, UNRIPE, UNRIPE, UNRIPE, RIPE, RIPE])
    pred = np.array([UNRIPE, UNRIPE, HALF, RIPE, HALF, UNRIPE])
    s = bench.grower_scores(y, pred)
    assert s["exact"] == pytest.approx(2 / 6, abs=1e-4)
    assert s["red_green"] == pytest.approx(3 / 6, abs=1e-4)  # green right twice, the red called half-ripe right
    assert (s["green_called_red"], s["green_called_ripe"], s["green"]) == (2, 1, 4)
    assert s["confusion"] == [[1, 1, 2, 0], [0, 1, 1, 0]]


def test_the_shipped_lr_can_be_the_baseline(bench):
    clf = RipenessClassifier.load(None)
    assert clf.kind == "lr" and clf.feature_set in bench.BEFORE_SETS
