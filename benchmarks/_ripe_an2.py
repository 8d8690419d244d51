import copy, pickle, sys
import numpy as np
sys.path.insert(0, "src"); sys.path.insert(0, "benchmarks")
from _ripe_analysis import replay, recs
from p2ag.decision.pick import PickGate
g = PickGate()
for r in recs:
    out, m, fr = replay(r, g)
    for t, f, why, probs in out:
        if (t["cls"] == "ripe" and t["ripe_reachable"]) or (t["cls"] == "half_ripe" and t["share"] > 0.7):
            pv = f.per_view
            s = " ".join(f"{o.view[:2]}:{o.label_probs['ripe']:.2f}/a{o.area_px:.0f}/v{(pv[o.view]['visibility'] or 0):.2f}" for o in f.observations)
            print(r["seed"], t["id"], t["cls"][:4], t["share"], why[:10], f"{f.label_probs['ripe']:.2f}", s)
