"""Procedural plants."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.sim.plant import DIAMETER_RANGE_M, FRUIT_CLASSES, LABORO_HSV, generate_plant, hsv_cv_to_rgb


@pytest.fixture(scope="module")
def many_plants():
    return [generate_plant(s) for s in range(60)]


def _flat(p):
    return [(f.id, f.cls, f.center_base_m.tolist(), f.radii_m.tolist(), f.rgba.tolist()) for f in p.fruits], \
        [[lf.center_base_m.tolist() for lf in leaf.leaflets] for leaf in p.leaves]


def test_same_seed_same_plant_other_seed_other_plant():
    assert _flat(generate_plant(3)) == _flat(generate_plant(3))
    assert _flat(generate_plant(3)) != _flat(generate_plant(4))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_plant_structure_is_valid(seed):
    p = generate_plant(seed, first_fruit_id=10)
    assert p.variety in ("normal", "cherry")
    assert len(p.trusses) >= 1 and len(p.leaves) >= 3
    ids = [f.id for f in p.fruits]
    assert ids == list(range(10, 10 + len(ids)))
    for t in p.trusses:
        assert 1 <= len(t.fruit_ids) <= 8  # 2 to 8 drawn; a crowded truss may lose one
    dmin, dmax = DIAMETER_RANGE_M[p.variety]
    for f in p.fruits:
        assert f.cls in FRUIT_CLASSES and f.variety == p.variety
        assert dmin * 0.96 <= 2 * f.radii_m[0] <= dmax * 1.04
        assert f.radii_m[2] < min(f.radii_m[:2])  # flattened
        assert np.allclose(f.R_base_fruit @ f.R_base_fruit.T, np.eye(3), atol=1e-9)
        assert f.attach_base_m[2] > f.top_base_m[2] - 1e-9  # hangs below its peduncle
        assert f.truss in {t.id for t in p.trusses} and f.id in p.trusses[f.truss].fruit_ids
    # fruit do not interpenetrate (bounding spheres)
    for i, a in enumerate(p.fruits):
        for b in p.fruits[i + 1:]:
            assert np.linalg.norm(a.center_base_m - b.center_base_m) >= max(a.radii_m) + max(b.radii_m)


def test_trusses_carry_two_to_eight_fruit_on_average(many_plants):
    counts = [len(t.fruit_ids) for p in many_plants for t in p.trusses]
    assert max(counts) <= 8 and np.mean(counts) >= 2.5
    assert sum(c >= 2 for c in counts) / len(counts) > 0.9


def test_all_classes_and_both_varieties_occur(many_plants):
    plants = many_plants
    classes = {f.cls for p in plants for f in p.fruits}
    assert classes == set(FRUIT_CLASSES)
    assert {p.variety for p in plants} == {"normal", "cherry"}


@pytest.mark.parametrize("cls", ["ripe", "half_ripe", "unripe"])
def test_fruit_colours_follow_laboro_hue(cls, many_plants):
    fruits = [f for p in many_plants for f in p.fruits if f.cls == cls]
    hues = []
    for f in fruits:
        h, _, _ = colorsys.rgb_to_hsv(*f.rgba[:3])
        h = h * 180.0
        hues.append(h - 180.0 if h > 120 else h)
    mean, sd = LABORO_HSV[cls]["h"]
    assert abs(np.mean(hues) - mean) < 1.5 * sd / np.sqrt(min(len(hues), 4)) + 1.0


def test_hsv_conversion_matches_opencv():
    import cv2

    rgb = hsv_cv_to_rgb(10, 200, 150)
    ref = cv2.cvtColor(np.uint8([[[10, 200, 150]]]), cv2.COLOR_HSV2RGB)[0, 0] / 255.0
    assert np.allclose(rgb, ref, atol=2 / 255)
