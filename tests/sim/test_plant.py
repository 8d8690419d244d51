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


# ----------------------------------------------------------------------------- foliage levels
def plant_digest(p) -> str:
    """A hash of every number of a plant (stem, leaves, trusses, fruit)."""
    import hashlib

    h = hashlib.sha256()
    arrs = [p.stem_base_m, p.node_base_m, p.stem_rgba, p.leaf_rgba, np.array([p.stem_radius_m])]
    for leaf in p.leaves:
        arrs.append(leaf.rachis_base_m)
        for lf in leaf.leaflets:
            arrs += [lf.center_base_m, lf.radii_m, lf.R_base_leaflet, lf.rgba, np.array([lf.texture])]
    for t in p.trusses:
        arrs += [t.peduncle_base_m, np.array(t.fruit_ids)]
    for f in p.fruits:
        arrs += [f.center_base_m, f.radii_m, f.R_base_fruit, f.attach_base_m, f.rgba, f.calyx_rgba,
                 np.array([f.specular, f.shininess, f.id, f.truss])]
        h.update(f.cls.encode())
        h.update(f.texture.encode())
    for a in arrs:
        h.update(np.ascontiguousarray(np.asarray(a, np.float64)).tobytes())
    h.update(p.variety.encode())
    return h.hexdigest()[:16]


def test_normal_foliage_is_the_plant_of_every_earlier_figure():
    # digests of the generator before the foliage levels existed (commit c1edf3b): same seeds, same plants, bit for bit
    pinned = {0: "072b38543f617fd3", 7: "b87d329d70ba7275", 1234: "b0a41bcb36d1b6bc"}
    for seed, digest in pinned.items():
        assert plant_digest(generate_plant(seed)) == digest
        assert plant_digest(generate_plant(seed, foliage="normal")) == digest


def test_dense_plants_are_crowded_and_sparse_ones_deleafed():
    from p2ag.sim.plant import FOLIAGE

    def leaf_area(p):
        return sum(float(np.prod(lf.radii_m[:2])) for leaf in p.leaves for lf in leaf.leaflets)

    seeds = range(20, 23)
    dense = [generate_plant(s, foliage="dense") for s in seeds]
    normal = [generate_plant(s) for s in seeds]
    sparse = [generate_plant(s, foliage=FOLIAGE["sparse"]) for s in seeds]
    assert all(p.foliage == "dense" for p in dense) and normal[0].foliage == "normal"
    assert sum(map(leaf_area, dense)) > 2 * sum(map(leaf_area, normal)) > 2 * sum(map(leaf_area, sparse))
    assert np.mean([len(p.trusses) for p in dense]) > np.mean([len(p.trusses) for p in normal])
    # leaves in front of the trusses: leaflets between the clusters and the robot (the robot is along -x)
    for p in dense:
        for t in p.trusses:
            c = np.mean([p.fruit(i).center_base_m for i in t.fruit_ids], axis=0) if t.fruit_ids else None
            if c is None:
                continue
            front = [lf for leaf in p.leaves for lf in leaf.leaflets
                     if lf.center_base_m[0] < c[0] - 0.02 and np.linalg.norm(lf.center_base_m[1:] - c[1:]) < 0.12]
            assert front, f"plant {p.seed} truss {t.id}: no leaflet in front"
    assert plant_digest(generate_plant(3, foliage="dense")) == plant_digest(generate_plant(3, foliage="dense"))


def test_unknown_foliage_is_refused():
    with pytest.raises(ValueError, match="foliage"):
        generate_plant(1, foliage="jungle")
