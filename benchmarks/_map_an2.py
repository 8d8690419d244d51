import pickle, sys, collections
import numpy as np
sys.path.insert(0, "src"); sys.path.insert(0, "benchmarks")
from _ripe_analysis import replay, recs
from p2ag.decision.pick import PickGate
rows = []
for r in recs:
    key = {(v["name"], o.id): tid for v in r["views"] for o, tid in zip(v["obs"], v["true_ids"])}
    out, m, fr = replay(r, PickGate())
    matched = {i: r["truth"][j] for i, j, _ in m.pairs}
    for i, f in enumerate(fr):
        t = matched.get(i)
        rows.append((f.n_views, max(o.score for o in f.observations), f.label, t["cls"] if t else None, (t or {}).get("ripe_reachable", False), f.radius_m, max(o.area_px for o in f.observations), min(v["valid_depth_frac"] for v in f.per_view.values())))
for nv in (1, 2):
    print("n_views", nv)
    for thr in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8):
        sel = [x for x in rows if x[0] == nv]
        drop = [x for x in sel if x[1] < thr]
        print(f"  score<{thr}: drops {len(drop)}: phantoms {sum(x[3] is None for x in drop)}, real {sum(x[3] is not None for x in drop)} (ripe reachable {sum(x[4] for x in drop)}, ripe {sum(x[3]=='ripe' for x in drop)}) of {len(sel)} ({sum(x[3] is None for x in sel)} phantoms)")
