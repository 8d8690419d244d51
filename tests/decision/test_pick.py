"""The pick model: fitting, JSON round trip with validation, and the "no pick" answer."""

from __future__ import annotations

import json

import numpy as np
import pytest

from p2ag.decision.grasp import GraspPlanner
from p2ag.decision.pick import EXTENDED_FEATURES, PAPER_FEATURES, PickGate, PickModel, decide, fallback_model
from p2ag.errors import InputError
from p2ag.types import Fruit, FruitObservation


def fruit(i, c, label="ripe", r=0.03, area=3000.0, depth=0.4, p_ripe=None, views=("centre", "left"), score=0.9, depth_frac=1.0):
    """A map fruit seen in ``views``, each view as sure of its label as the fused probabilities."""
    pr = p_ripe if p_ripe is not None else (0.95 if label == "ripe" else 0.05)
    probs = {"ripe": pr, "half_ripe": 0.03, "unripe": 0.9 if label == "unripe" else 0.01, "rotten": 0.01}
    obs = [FruitObservation(id=i, view=v, bbox_xyxy=np.zeros(4), score=score, area_px=area, centroid_px=np.zeros(2),
                            depth_m=depth, width_m=2 * r, label=label, label_probs=probs) for v in views]
    per_view = {v: {"score": score, "valid_depth_frac": depth_frac} for v in views}
    return Fruit(id=i, center_base_m=np.array(c, float), radius_m=r, label=label, label_probs=probs, observations=obs,
                 visibility=0.8, width_m=2 * r, per_view=per_view)


def synthetic_rows(rng, n=300):
    rows, y = [], []
    for _ in range(n):
        depth = rng.uniform(0.25, 0.8)
        width = rng.uniform(0.04, 0.08)
        area = (600 * width / depth) ** 2
        row = {"depth_m": depth, "width_m": width, "area_px": area, "p_ripe": rng.uniform(0.5, 1), "radius_m": width / 2,
               "visibility": rng.uniform(0.2, 1), "clearance_m": rng.uniform(-0.03, 0.05), "reach_margin_m": 0.6 - depth}
        rows.append(row)
        y.append(int(depth < 0.55 and row["clearance_m"] > 0))
    return rows, y


def test_fit_learns_the_rule_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    rows, y = synthetic_rows(rng)
    ext = PickModel.fit("extended", EXTENDED_FEATURES, rows, y)
    paper = PickModel.fit("paper", PAPER_FEATURES, rows, y)
    test_rows, yt = synthetic_rows(np.random.default_rng(1))
    acc_ext = ((ext.predict_proba(ext.matrix(test_rows)) > 0.5) == np.array(yt, bool)).mean()
    acc_paper = ((paper.predict_proba(paper.matrix(test_rows)) > 0.5) == np.array(yt, bool)).mean()
    assert acc_ext > 0.85 and acc_ext > acc_paper  # only the extended model sees the clearance
    ext.save(tmp_path / "m.json")
    back = PickModel.load(tmp_path / "m.json")
    assert np.allclose(back.predict_proba(back.matrix(test_rows)), ext.predict_proba(ext.matrix(test_rows)))


def test_load_validates(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="bad.json"):
        PickModel.load(p)
    good = fallback_model("paper").to_json()
    good["coef"] = good["coef"][:2]
    p.write_text(json.dumps(good))
    with pytest.raises(InputError, match="coef"):
        PickModel.load(p)
    with pytest.raises(InputError, match="not found"):
        PickModel.load(tmp_path / "missing.json")


def test_no_pick_when_nothing_is_ripe():
    fruits = [fruit(0, [0.5, 0.0, 0.6], "unripe"), fruit(1, [0.5, 0.1, 0.6], "unripe")]
    d = decide(fruits, fallback_model("extended"), GraspPlanner())
    assert not d.plan.pick and "ripe" in d.plan.reason
    assert all(f.pick_probability == 0.0 for f in fruits)
    d = decide([], fallback_model("paper"), GraspPlanner())
    assert not d.plan.pick


def test_best_fruit_is_the_highest_probability_ripe_one():
    fruits = [fruit(0, [0.5, 0.0, 0.6], "unripe"), fruit(1, [0.5, 0.2, 0.6], "ripe"), fruit(2, [3.0, 0.0, 0.6], "ripe")]
    d = decide(fruits, fallback_model("extended"), GraspPlanner(), threshold=0.01)
    assert d.plan.pick and d.plan.fruit_id == 1  # fruit 2 is out of reach
    assert d.probabilities[2] == 0.0
    assert d.plan.T_base_grasp is not None and np.allclose(d.plan.grasp_center_base_m, fruits[1].center_base_m)


def test_a_blocked_fruit_waits_for_its_neighbours():
    # fruit 1 sits in a ring of touching fruit: no approach corridor is clear
    centre = np.array([0.55, 0.0, 0.6])
    ring = [fruit(k + 2, centre + 0.055 * np.array([np.cos(a), np.sin(a), 0.0]), "unripe")
            for k, a in enumerate(np.linspace(0, 2 * np.pi, 10, endpoint=False))]
    ring += [fruit(20, centre + [0, 0, 0.055], "unripe"), fruit(21, centre - [0, 0, 0.055], "unripe")]
    fruits = [fruit(1, centre, "ripe"), *ring]
    planner = GraspPlanner()
    free = decide(fruits, fallback_model("extended"), planner, threshold=0.01)
    assert free.plan.fruit_id == 1 and free.grasps[1].clearance_m < 0  # without the rule it would push through
    d = decide(fruits, fallback_model("extended"), planner, threshold=0.01, min_clearance_m=0.0)
    assert 1 in d.blocked and not d.plan.pick and "blocked" in d.plan.reason
    assert d.probabilities[1] == 0.0


def test_the_pick_gate_stops_unsure_unsupported_and_ungraspable_fruit(tmp_path):
    """A fruit labelled ripe is picked only when every view agrees it is ripe, it is seen twice (or
    once, confidently, with depth over its mask) and the gripper holds its size."""
    planner = GraspPlanner()
    model = fallback_model("extended")
    at = [0.5, 0.1, 0.6]
    cases = {
        "below_ripeness_gate": fruit(1, at, p_ripe=0.55),
        "too_little_support": fruit(1, at, views=("centre",), score=0.5),
        "not_graspable": fruit(1, at, r=0.06),
    }
    for why, f in cases.items():
        d = decide([f], model, planner, threshold=0.01)
        assert not d.plan.pick and d.gated == {1: why} and d.probabilities[1] == 0.0
        assert "pick gate" in d.plan.reason
    one_view_sure = fruit(1, at, views=("centre",), score=0.95, depth_frac=0.95)
    assert decide([one_view_sure], model, planner, threshold=0.01).plan.pick
    # one view that sees it green (not merely its orange shoulders) stops the pick, whatever the fused probability
    f = fruit(1, at)
    f.observations[1].label_probs = {**f.observations[1].label_probs, "ripe": 0.1}
    assert decide([f], model, planner, threshold=0.01).gated == {1: "below_ripeness_gate"}
    # the gate travels with the model file
    m = PickModel(**{**model.__dict__, "gate": PickGate(min_p_ripe=0.5)})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate == PickGate(min_p_ripe=0.5)
    bad = m.to_json()
    bad["gate"] = {"min_p_ripe": "high"}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match="gate"):
        PickModel.load(tmp_path / "bad.json")


def test_the_shipped_gate_is_the_one_chosen_on_the_tuning_plants():
    """The cuts chosen on tuning plants 200..259 (benchmarks/bench_ripeness_fusion.py): a ripe fruit
    whose view from above sees its orange shoulders (p_ripe 0.3 there) passes; a half-ripe fruit that
    one view sees green (0.05) does not; a single view must be a very confident detection (the
    phantoms labelled ripe there scored 0.61-0.80, the real single-view fruit 0.93-1.0)."""
    from p2ag.decision.pick import default_pick_model

    for kind in ("paper", "extended", None):
        assert default_pick_model(kind).gate == PickGate()
    gate = PickGate()
    at = [0.5, 0.1, 0.6]
    ripe = fruit(1, at, views=("left", "centre", "right", "top"))
    ripe.observations[3].label_probs = {**ripe.observations[3].label_probs, "ripe": 0.3}
    assert gate.reason(ripe) is None
    half = fruit(1, at, views=("left", "centre", "right", "top"))
    half.observations[1].label_probs = {**half.observations[1].label_probs, "ripe": 0.05}
    assert gate.reason(half) == "below_ripeness_gate"
    # the view from above of a ripe fruit seen with the stage-6 segmenter: p_ripe 0.18 there passes (it did not at 0.20);
    # half-ripe fruit labelled ripe had a least ripe view of 0.000 on those plants (0.085 at most before): 0.12 stops
    ripe.observations[3].label_probs = {**ripe.observations[3].label_probs, "ripe": 0.18}
    assert gate.reason(ripe) is None
    half.observations[1].label_probs = {**half.observations[1].label_probs, "ripe": 0.12}
    assert gate.reason(half) == "below_ripeness_gate"
    assert gate.reason(fruit(1, at, p_ripe=0.58)) == "below_ripeness_gate"
    assert gate.reason(fruit(1, at, views=("left",), score=0.8)) == "too_little_support"
    assert gate.reason(fruit(1, at, views=("left",), score=0.95)) is None


def test_the_gate_judges_graspability_by_the_fit_not_by_the_outline():
    """The outline radius does not pass a fruit the fit measures too small: on tuning plants it measured ripe
    fruit under the gripper's smallest radius above it (docs/RESULTS.md)."""
    gate = PickGate()
    f = fruit(1, [0.5, 0.1, 0.6], r=0.010)
    f.outline_radius_m = 0.016
    assert gate.reason(f) == "not_graspable"
    f.radius_m = 0.013
    assert gate.reason(f) is None


def test_the_least_ripe_view_check_can_leave_out_views_that_saw_little_of_the_fruit(tmp_path):
    """With ``min_view_visibility`` a view that saw a sliver of the fruit does not veto it (the confirming
    look's rule for its close-up); a view that saw enough still does, and with no such view every view counts."""
    at = [0.5, 0.1, 0.6]
    f = fruit(1, at, views=("left", "centre", "right", "top"))
    for v, vis in zip(("left", "centre", "right", "top"), (0.9, 0.3, 0.8, 0.7)):
        f.per_view[v]["visibility"] = vis
    f.observations[1].label_probs = {**f.observations[1].label_probs, "ripe": 0.02}  # the sliver sees it green
    assert PickGate().reason(f) == "below_ripeness_gate"
    gate = PickGate(min_view_visibility=0.5)
    assert gate.reason(f) is None
    f.observations[3].label_probs = {**f.observations[3].label_probs, "ripe": 0.02}  # a view of 0.7 sees it green
    assert gate.reason(f) == "below_ripeness_gate"
    slivers = fruit(1, at, views=("left", "centre"))
    for v in slivers.per_view:
        slivers.per_view[v]["visibility"] = 0.2
    slivers.observations[0].label_probs = {**slivers.observations[0].label_probs, "ripe": 0.02}
    assert gate.reason(slivers) == "below_ripeness_gate"
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": gate})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate.min_view_visibility == 0.5


def test_the_least_ripe_view_check_can_leave_out_views_the_image_cuts_off(tmp_path):
    """With ``min_view_border_px`` a view whose mask reaches the image's edge does not veto the fruit (the part
    left in the image may be its green shoulders); a whole view still does, and with no whole view every view counts."""
    at = [0.5, 0.1, 0.6]
    f = fruit(1, at, views=("left", "centre", "right", "top"))
    for o, b in zip(f.observations, (40, 0, 25, 1)):
        o.border_px = b
    f.observations[1].label_probs = {**f.observations[1].label_probs, "ripe": 0.02}  # cut off by the image, green
    assert PickGate().reason(f) == "below_ripeness_gate"
    gate = PickGate(min_view_border_px=2)
    assert gate.reason(f) is None
    f.observations[2].label_probs = {**f.observations[2].label_probs, "ripe": 0.02}  # a whole view sees it green
    assert gate.reason(f) == "below_ripeness_gate"
    cut = fruit(1, at, views=("left", "centre"))
    for o in cut.observations:
        o.border_px = 0
    cut.observations[0].label_probs = {**cut.observations[0].label_probs, "ripe": 0.02}
    assert gate.reason(cut) == "below_ripeness_gate"
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": gate})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate.min_view_border_px == 2


def test_a_fruit_whose_views_show_mostly_green_skin_is_not_picked_whatever_its_label(tmp_path):
    """``min_coloured_px_share``: the area-weighted share of red-to-orange pixels over the views must reach the
    cut; views without the share do not count, and with none the check is skipped."""
    f = fruit(1, [0.5, 0.1, 0.6], views=("left", "centre", "right"))
    assert PickGate().reason(f) is None  # no view measured its pixels: skipped
    for o, area, share in zip(f.observations, (1000.0, 3000.0, 1000.0), (0.9, 0.3, 0.9)):
        o.area_px, o.coloured_px_share = area, share
    # (0.9 + 0.9 + 3 x 0.3) / 5 = 0.54: just over the shipped 0.5
    assert PickGate().min_coloured_px_share == 0.5 and PickGate().reason(f) is None
    f.observations[0].coloured_px_share = 0.4  # (0.4 + 0.9 + 0.9) / 5 = 0.44
    assert PickGate().reason(f) == "below_ripeness_gate"
    assert PickGate(min_coloured_px_share=0.0).reason(f) is None
    f.observations[1].coloured_px_share = None  # the big green view unmeasured: (0.4 + 0.9) / 2 = 0.65
    assert PickGate().reason(f) is None
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": PickGate(min_coloured_px_share=0.7)})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate.min_coloured_px_share == 0.7


def test_a_fruit_whose_surface_shows_too_little_colour_or_whose_shoulders_no_view_saw_is_not_picked(tmp_path):
    """``min_surface_coloured_share`` and ``require_shoulders_seen`` read the map's surface colour
    (Fruit.surface_coloured_share, Fruit.surface_shoulders_seen); unmeasured, they are skipped; shipped 0.88 and on."""
    f = fruit(1, [0.5, 0.1, 0.6])
    gate = PickGate()
    assert gate.min_surface_coloured_share == 0.88 and gate.require_shoulders_seen == 1.0
    assert gate.reason(f) is None  # nothing measured: skipped
    f.surface_coloured_share, f.surface_shoulders_seen = 0.87, True
    assert gate.reason(f) == "below_ripeness_gate"
    assert PickGate(min_surface_coloured_share=0.0).reason(f) is None  # off
    f.surface_coloured_share = 0.93
    assert gate.reason(f) is None
    f.surface_shoulders_seen = False  # every view from below: the shoulders, the last part to colour, unseen
    assert gate.reason(f) == "below_ripeness_gate"
    assert PickGate(require_shoulders_seen=0.0).reason(f) is None
    gate = PickGate(min_surface_coloured_share=0.9, require_shoulders_seen=1.0)
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": gate})
    m.save(tmp_path / "m.json")
    loaded = PickModel.load(tmp_path / "m.json").gate
    assert loaded.min_surface_coloured_share == 0.9 and loaded.require_shoulders_seen == 1.0


def test_a_fruit_seen_red_up_to_the_band_under_its_shoulders_passes_without_a_view_of_them(tmp_path):
    """``shoulders_lower_share`` (off in the shipped gate: over 1; measured at 0.90): the shoulders rule lets a fruit
    pass whose surface share's lower bound (Fruit.surface_lower_share: the unseen top taken green) reaches it."""
    f = fruit(1, [0.5, 0.1, 0.6])
    f.surface_coloured_share, f.surface_shoulders_seen, f.surface_lower_share = 1.0, False, 0.9
    assert PickGate().shoulders_lower_share > 1 and PickGate().reason(f) == "below_ripeness_gate"  # off
    f.surface_lower_share = None
    gate = PickGate(shoulders_lower_share=0.90)
    assert gate.reason(f) == "below_ripeness_gate" and gate.wants_shoulders(f)  # no lower bound measured
    f.surface_lower_share = 0.9  # bands 0..8 seen red: 0.9 whatever the shoulders show
    assert gate.reason(f) is None and not gate.wants_shoulders(f)
    f.surface_lower_share = 0.86  # a band under the shoulders not red (or not seen)
    assert gate.reason(f) == "below_ripeness_gate" and gate.wants_shoulders(f)
    f.surface_lower_share = 0.95
    assert PickGate(shoulders_lower_share=2.0).reason(f) == "below_ripeness_gate"  # off
    assert gate.reason(f) is None
    assert PickGate(require_shoulders_seen=0.0).wants_shoulders(f) is False
    f.surface_coloured_share = 0.85  # the surface check still applies
    assert gate.reason(f) == "below_ripeness_gate"
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": PickGate(shoulders_lower_share=0.92)})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate.shoulders_lower_share == 0.92


def test_a_fruit_whose_every_side_seen_is_red_passes_a_doubting_view_with_the_surface_rescue():
    """``surface_rescue_share``: the classifier's checks may be overruled by the surface, with the shoulders seen only."""
    f = fruit(1, [0.5, 0.1, 0.6], views=("left", "centre", "right"))
    f.observations[1].label_probs = {**f.observations[1].label_probs, "ripe": 0.05}  # one view doubts it
    f.surface_coloured_share, f.surface_shoulders_seen = 0.98, True
    assert PickGate(surface_rescue_share=0.0).reason(f) == "below_ripeness_gate"  # off
    gate = PickGate()
    assert gate.surface_rescue_share == 0.96 and gate.reason(f) is None
    f.surface_shoulders_seen = False
    assert gate.reason(f) == "below_ripeness_gate"
    f.surface_shoulders_seen, f.surface_coloured_share = True, 0.95
    assert gate.reason(f) == "below_ripeness_gate"
    f.surface_coloured_share, f.radius_m = 0.98, 0.008  # the checks after the classifier's still apply
    assert gate.reason(f) == "not_graspable"


def test_a_fruit_with_dark_patches_over_its_skin_in_most_views_is_not_picked_when_the_check_is_on(tmp_path):
    """``max_dark_px_share`` (off in the shipped gate: 1; measured at 0.15) reads Fruit.dark_px_share, the median of its
    views' dark skin shares (rot's brown patches): one view's shadow does not stop a fruit, patches seen from most
    sides do; unmeasured, the check is skipped."""
    f = fruit(1, [0.5, 0.1, 0.6], views=("left", "centre", "right"))
    assert PickGate().max_dark_px_share == 1.0
    gate = PickGate(max_dark_px_share=0.15)
    assert gate.reason(f) is None  # nothing measured: skipped
    for o, dark in zip(f.observations, (0.02, 0.61, 0.05)):  # a leaf's shadow in one view
        o.dark_px_share = dark
    assert f.dark_px_share == pytest.approx(0.05) and gate.reason(f) is None
    f.observations[0].dark_px_share = 0.25  # patches from two sides: median 0.25
    assert gate.reason(f) == "below_ripeness_gate"
    assert PickGate().reason(f) is None  # the shipped gate: off
    f.observations[0].dark_px_share = f.observations[1].dark_px_share = None  # one view measured: its share
    assert f.dark_px_share == pytest.approx(0.05) and gate.reason(f) is None
    m = PickModel(**{**fallback_model("extended").__dict__, "gate": PickGate(max_dark_px_share=0.2)})
    m.save(tmp_path / "m.json")
    assert PickModel.load(tmp_path / "m.json").gate.max_dark_px_share == 0.2


def test_the_surface_rescue_does_not_vouch_for_a_fruit_the_classifier_thinks_may_be_rotten():
    """``surface_rescue_max_p_rotten`` (shipped 0.10): a red surface says nothing against rot; a fruit of fused
    0.54 ripe / 0.45 rotten stays below the gate however red its surface, one of 0.54 ripe / 0.45 half-ripe is rescued."""
    f = fruit(1, [0.5, 0.1, 0.6], views=("left", "centre", "right"))
    f.surface_coloured_share, f.surface_shoulders_seen = 1.0, True
    f.label_probs = {"ripe": 0.54, "half_ripe": 0.01, "unripe": 0.0, "rotten": 0.45}
    gate = PickGate()
    assert gate.surface_rescue_max_p_rotten == 0.10 and gate.reason(f) == "below_ripeness_gate"
    assert PickGate(surface_rescue_max_p_rotten=1.0).reason(f) is None
    f.label_probs = {"ripe": 0.54, "half_ripe": 0.45, "unripe": 0.01, "rotten": 0.0}
    assert gate.reason(f) is None
    assert PickGate.from_json(PickGate(surface_rescue_max_p_rotten=0.2).to_json()).surface_rescue_max_p_rotten == 0.2
