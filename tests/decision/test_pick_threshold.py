"""The pick threshold is chosen so that no wrong pick gets through, on out-of-fold probabilities."""

import numpy as np

from p2ag.decision.train import is_wrong_pick, threshold_for_zero_wrong_picks


def test_threshold_sits_just_above_the_worst_wrong_pick():
    p = np.array([0.9, 0.8, 0.35, 0.3, 0.1, np.nan])
    y = [1, 1, 1, 0, 0, 1]
    wrong = [False, False, False, True, True, False]
    thr, rep = threshold_for_zero_wrong_picks(p, y, wrong)
    assert thr == 0.32 and rep["max_wrong_pick_p"] == 0.3
    assert rep["recall"] == 1.0 and rep["rows"] == 5  # the NaN row (no out-of-fold model) is left out
    assert rep["recall_at_0.5"] == round(2 / 3, 3)


def test_threshold_is_clipped():
    thr, _ = threshold_for_zero_wrong_picks(np.array([0.99, 0.5]), [1, 0], [False, True], ceiling=0.9)
    assert thr == 0.52
    thr, _ = threshold_for_zero_wrong_picks(np.array([0.99, 0.98]), [1, 0], [False, True])
    assert thr == 0.9
    thr, rep = threshold_for_zero_wrong_picks(np.array([0.6]), [1], [False])
    assert thr == 0.2 and rep["wrong_pick_rows"] == 0


def test_what_counts_as_a_wrong_pick():
    ripe = {"y": 0, "gt_id": 3, "gt_cls": "ripe", "graspable": True, "ripe_reachable": 0}
    assert not is_wrong_pick(ripe)  # blocked or out of reach: the arm's IK and the clearance decide, not a wrong pick
    assert is_wrong_pick({**ripe, "gt_cls": "half_ripe"})
    assert is_wrong_pick({**ripe, "graspable": False})
    assert is_wrong_pick({**ripe, "gt_id": None, "gt_cls": None})  # a map fruit that is no real fruit
    assert not is_wrong_pick({"y": 0, "ripe_reachable": 1})  # older rows: ripe_reachable, then the label
    assert is_wrong_pick({"y": 0})
