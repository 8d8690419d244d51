import pickle, sys
sys.path.insert(0, "src"); sys.path.insert(0, "benchmarks")
from _ripe_analysis import replay, recs
from p2ag.decision.pick import PickGate
g = PickGate()
for r in recs:
    tid_of = {}
    for v in r["views"]:
        for o, tid in zip(v["obs"], v["true_ids"]):
            tid_of[id(o)] = tid
    # replay deep-copies, so match by (view, obs.id)
    key = {(v["name"], o.id): tid for v in r["views"] for o, tid in zip(v["obs"], v["true_ids"])}
    out, m, fr = replay(r, g)
    for t, f, why, probs in out:
        if t["cls"] == "ripe" and t["ripe_reachable"]:
            for o in f.observations:
                if o.label_probs["ripe"] < 0.5:
                    print(r["seed"], t["id"], t["share"], o.view, o.id, "true:", key[(o.view, o.id)], o.label, {k: round(v, 2) for k, v in o.label_probs.items()}, int(o.area_px), round(o.score, 2))
