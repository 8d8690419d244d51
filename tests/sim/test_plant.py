"""Procedural plants."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from p2ag.sim.plant import DIAMETER_RANGE_M, FRUIT_CLASSES, generate_plant, hsv_cv_to_rgb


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


def test_class_is_laboro_rule_on_the_painted_share_and_balance_is_laboro_like(many_plants):
    from p2ag.sim.ripening import coloured_mask, coloured_share, laboro_class, usda_stage

    fruits = [f for p in many_plants for f in p.fruits]
    for f in fruits[::7]:  # the stored share is the one measured on the fruit's own painted surface
        assert f.coloured_share == pytest.approx(coloured_share(coloured_mask(f.colour, f.radii_m), f.radii_m), abs=1e-4)
    for f in fruits:
        assert 0.0 <= f.maturity <= 1.0 and 0.0 <= f.coloured_share <= 1.0
        assert f.usda_stage == usda_stage(f.coloured_share)
        if f.cls != "rotten":
            assert f.cls == laboro_class(f.coloured_share)
    sound = [f for f in fruits if f.cls != "rotten"]
    share = {c: sum(f.cls == c for f in sound) / len(sound) for c in ("ripe", "half_ripe", "unripe")}
    # Laboro: about 16 % fully ripened, 17 % half ripened, 66 % green
    assert abs(share["ripe"] - 0.16) < 0.05 and abs(share["half_ripe"] - 0.17) < 0.05 and abs(share["unripe"] - 0.66) < 0.07
    # riper fruit show more colour: the share rises with maturity
    m = np.array([f.maturity for f in sound])
    c = np.array([f.coloured_share for f in sound])
    assert np.corrcoef(m, c)[0, 1] > 0.95
    assert {f.usda_stage for f in fruits} == {"green", "breakers", "turning", "pink", "light_red", "red"}


def test_laboro_and_usda_cuts():
    from p2ag.sim.ripening import laboro_class, usda_stage

    assert [laboro_class(s) for s in (0.0, 0.29, 0.30, 0.89, 0.90, 1.0)] == ["unripe", "unripe", "half_ripe", "half_ripe", "ripe", "ripe"]
    assert [usda_stage(s) for s in (0.0, 0.05, 0.10, 0.2, 0.45, 0.75, 0.95)] == \
        ["green", "breakers", "breakers", "turning", "pink", "light_red", "red"]


def test_colour_spreads_from_the_blossom_end_and_is_redder_there():
    import cv2

    from p2ag.sim.ripening import FruitColour, fruit_surface

    radii = (0.03, 0.03, 0.025)
    rows = {}
    for m in (0.15, 0.5, 1.0):
        rgb, col = fruit_surface(FruitColour(m, 0.0, 0.0, 0.0, blossom_hue_drop=4.0, shoulder=0.0, pattern_seed=5), radii)
        rows[m] = col.mean(axis=1)  # share coloured per row: row 0 at the calyx, the last at the blossom end
        h = len(rows[m])
        assert rows[m][-h // 6:].mean() >= rows[m][: h // 6].mean()  # bottom before top
    assert rows[0.15][-h // 6:].mean() > 0.5 and rows[0.15][: h // 2].mean() < 0.05
    assert rows[0.5].mean() > rows[0.15].mean() and rows[1.0].mean() > 0.95
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).astype(float)
    hue = np.where(hsv[..., 0] > 120, hsv[..., 0] - 180, hsv[..., 0])
    drop = np.median(hue[h // 2 - 2: h // 2 + 2]) - np.median(hue[-h // 8:])  # equator minus blossom end
    assert 1.0 <= drop <= 6.0  # 2-12 degrees (OpenCV hue is degrees / 2)
    # the same draws paint the same texture
    again, _ = fruit_surface(FruitColour(1.0, 0.0, 0.0, 0.0, blossom_hue_drop=4.0, shoulder=0.0, pattern_seed=5), radii)
    assert np.array_equal(rgb, again)


def test_hsv_conversion_matches_opencv():
    import cv2

    rgb = hsv_cv_to_rgb(10, 200, 150)
    ref = cv2.cvtColor(np.uint8([[[10, 200, 150]]]), cv2.COLOR_HSV2RGB)[0, 0] / 255.0
    assert np.allclose(rgb, ref, atol=2 / 255)


# ----------------------------------------------------------------------------- foliage levels
def plant_digest(p, colour: bool = True) -> str:
    """A hash of every number of a plant (stem, leaves, trusses, fruit); ``colour=False`` leaves out
    what the ripening model paints (each fruit's class, albedo and colour draws), keeping the geometry."""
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
        arrs += [f.center_base_m, f.radii_m, f.R_base_fruit, f.attach_base_m, f.calyx_rgba,
                 np.array([f.specular, f.shininess, f.id, f.truss])]
        if colour:
            arrs += [f.rgba, np.array([f.maturity, f.coloured_share])]
            h.update(f.cls.encode())
            h.update(repr(f.colour).encode())
        h.update(f.texture.encode())
    for a in arrs:
        # rounded to 1e-9 (a nanometre): the last bits of a float differ with the CPU's BLAS kernels (OpenBLAS
        # picks SkylakeX on one AMD EPYC host and Haswell/Zen on another), the plant does not
        h.update(np.ascontiguousarray(np.round(np.asarray(a, np.float64), 9) + 0.0).tobytes())
    h.update(p.variety.encode())
    return h.hexdigest()[:16]


def test_normal_foliage_is_the_plant_of_every_earlier_figure():
    # geometry digests (colour left out) of the generator before the ripening model (commit 6382f2c), which
    # drew the same numbers as before the foliage levels existed: same seeds, same plants, to the nanometre.
    # (Pinned unrounded they were e407646936c04cfe, 91fb2827834cee8f, f83e04e5e5542084 and dense 7ad12dd4a7ce0508
    # with OpenBLAS's SkylakeX kernels; the rounded ones below are the same on SkylakeX, Zen, Haswell, Sandybridge.)
    pinned = {0: "e6b5c66f0150963c", 7: "540fe40742cb4393", 1234: "0369bdda2a5dc946"}
    for seed, digest in pinned.items():
        assert plant_digest(generate_plant(seed), colour=False) == digest
        assert plant_digest(generate_plant(seed, foliage="normal"), colour=False) == digest
    assert plant_digest(generate_plant(3, foliage="dense"), colour=False) == "25260c228a7bba0d"
    assert plant_digest(generate_plant(0)) == plant_digest(generate_plant(0))  # colour included: deterministic too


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


def test_a_green_fruit_is_never_painted_orange():
    """Plant 240's fruit 8 (coloured share 0.003) drew its hue 3.6 standard deviations low, which painted
    its green skin orange; the draw is cut at Z_HUE_MAX, so the skin stays yellow-green or greener (the
    cut comes after the draw: the geometry digests pinned above are those of the uncut generator)."""
    import cv2

    from p2ag.sim.ripening import GREEN_HSV, PER_FRUIT_SD, Z_HUE_MAX, fruit_surface

    p = generate_plant(240)
    f = next(x for x in p.fruits if x.id == 8)
    assert f.cls == "unripe" and f.coloured_share < 0.01
    assert f.colour.z_hue == -Z_HUE_MAX
    rgb, coloured = fruit_surface(f.colour, f.radii_m)
    hue = cv2.cvtColor(rgb[None, ~coloured], cv2.COLOR_RGB2HSV)[0, :, 0].astype(float)
    assert np.median(hue) >= GREEN_HSV[0] - PER_FRUIT_SD["h_green"] * Z_HUE_MAX - 1.5  # mottling: +-1 hue unit
    assert np.median(hue) > 20  # the break colour (orange) is hue 15
    assert all(abs(g.colour.z_hue) <= Z_HUE_MAX for g in p.fruits)
