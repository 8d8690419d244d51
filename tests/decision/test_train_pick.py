"""How ``p2ag train pick`` spreads plants over perceptions and depth modes."""

from __future__ import annotations


def test_perceptions_take_turns_after_a_full_round_of_depth_modes(monkeypatch):
    import p2ag.sim.survey as survey
    from p2ag.sim.survey import collect_rows

    calls = []

    def fake_survey(seed, perception, cfg, pipeline=None):
        calls.append((seed, perception, cfg.depth_mode))
        return {"rows": [{"plant": seed, "label": "ripe", "y": 1, "features": {}}]}

    monkeypatch.setattr(survey, "survey_plant", fake_survey)
    percs = ["pipeline", "gt"]
    rows = collect_rows(range(10, 16), percs, ("ideal", "stereo"))
    assert [c[1:] for c in calls] == [("pipeline", "ideal"), ("pipeline", "stereo"), ("gt", "ideal"), ("gt", "stereo"),
                                      ("pipeline", "ideal"), ("pipeline", "stereo")]
    assert [(r["plant"], r["perception"], r["depth_mode"]) for r in rows] == [(s, p, d) for s, p, d in calls]
    # one perception on its own behaves as before
    calls.clear()
    collect_rows([1, 2, 3], "gt", ("ideal",))
    assert [c[1:] for c in calls] == [("gt", "ideal")] * 3


def test_foliage_levels_take_turns_after_a_full_round_of_perceptions_and_depth_modes(monkeypatch):
    import p2ag.sim.survey as survey
    from p2ag.sim.survey import collect_rows

    calls = []

    def fake_survey(seed, perception, cfg, pipeline=None):
        calls.append((seed, perception, cfg.depth_mode, cfg.foliage, cfg.viewpoints, cfg.max_views))
        return {"rows": [{"plant": seed, "label": "ripe", "y": 1, "features": {}}]}

    monkeypatch.setattr(survey, "survey_plant", fake_survey)
    rows = collect_rows(range(20, 26), ["pipeline", "gt"], ("ideal",), foliage=("normal", "dense"),
                        views_by_foliage={"dense": ("nbv", 8)})
    assert [c[1:] for c in calls] == [("pipeline", "ideal", "normal", "quarter-sphere", None),
                                      ("gt", "ideal", "normal", "quarter-sphere", None),
                                      ("pipeline", "ideal", "dense", "nbv", 8), ("gt", "ideal", "dense", "nbv", 8),
                                      ("pipeline", "ideal", "normal", "quarter-sphere", None),
                                      ("gt", "ideal", "normal", "quarter-sphere", None)]
    assert [r["foliage"] for r in rows] == ["normal", "normal", "dense", "dense", "normal", "normal"]
    # the default is one level, normal, looked at with the quarter sphere
    calls.clear()
    collect_rows([1, 2], "gt", ("ideal", "stereo"))
    assert {c[3:] for c in calls} == {("normal", "quarter-sphere", None)}


def test_model_card_names_the_foliage_levels_and_how_they_were_looked_at():
    from p2ag.decision.train import model_card

    m = {"accuracy": 0.9, "precision": 1.0, "recall": 0.8, "n": 10}
    thr = {"value": 0.9, "max_wrong_pick_p": 0.88, "wrong_pick_rows": 3, "rows": 30, "recall": 0.5, "recall_at_0.5": 0.8}
    rep = {"rows": 100, "candidates": 30, "train_rows": 20, "train_positive": 10, "test_rows": 10, "test_positive": 5,
           "paper": m, "extended": m, "paper_threshold": thr, "extended_threshold": thr, "default": "extended"}
    card = model_card(rep, "gt", range(1000, 1008), ["ideal"], foliage=["normal", "dense"], survey_views={"dense": ("nbv", 8)})
    assert "seeds 1000..1007" in card and "`--foliage normal,dense`" in card
    assert "normal: the four quarter-sphere views; dense: the four views, then nbv views (budget 8)" in card
    one = model_card(rep, "gt", range(1000, 1004), ["ideal"])
    assert "foliage normal. One look per plant (the four quarter-sphere views)" in one and "--foliage" not in one
