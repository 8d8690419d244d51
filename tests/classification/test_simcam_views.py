"""benchmarks/simcam_harvest_views.py: the classifier's training views stay off every tuning and
held-out seed range, and its close-ups stand where the confirming look does."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "simcam_harvest_views.py"


def _module():
    spec = importlib.util.spec_from_file_location("simcam_harvest_views", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("seed, plants", [(4010, 5), (3990, 20), (250, 30), (9600, 1), (1059, 3), (2249, 1)])
def test_training_seeds_that_touch_a_reserved_range_are_refused(seed, plants):
    with pytest.raises(SystemExit, match="reserved"):
        _module().check_seeds(seed, plants)


def test_training_seeds_outside_the_reserved_ranges_pass():
    mod = _module()
    mod.check_seeds(8700, 100)
    mod.check_seeds(3980, 20)  # 3980..3999 ends just before the held-out plants


@pytest.mark.parametrize("tilt", [0.0, 30.0, -30.0])
def test_a_close_up_looks_at_the_fruit_from_the_plant_s_outside_at_the_confirming_distance(tilt):
    mod = _module()
    centre = np.array([0.55, 0.10, 0.80])
    axis = np.array([0.80, 0.10])  # the plant's stem: the fruit hangs on its -x side
    T = mod.close_up_pose(centre, axis, 0.03, 0.12, tilt)
    eye, z = T[:3, 3], T[:3, 2]
    to_fruit = centre - eye
    assert math.isclose(np.linalg.norm(to_fruit), 0.12 + 0.03 + mod.LOOK_BACK_M, rel_tol=1e-9)
    assert np.allclose(z, to_fruit / np.linalg.norm(to_fruit), atol=1e-9)  # optical axis on the fruit
    assert eye[0] < centre[0]  # outside the plant
    elevation = math.degrees(math.asin((eye[2] - centre[2]) / np.linalg.norm(to_fruit)))
    assert math.isclose(elevation, -tilt, abs_tol=1e-6)  # positive tilt: from below
