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
