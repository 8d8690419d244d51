import pickle, sys, collections
import numpy as np
sys.path.insert(0, "src"); sys.path.insert(0, "benchmarks")
from _ripe_analysis import replay, recs
from p2ag.decision.pick import PickGate
kinds = collections.Counter(); n_map = n_gt = n_m = 0
for r in recs:
    key = {(v["name"], o.id): tid for v in r["views"] for o, tid in zip(v["obs"], v["true_ids"])}
    out, m, fr = replay(r, PickGate())
    n_map += len(fr); n_gt += len(r["truth"]); n_m += len(m.pairs)
    matched_gt = {r["truth"][j]["id"]: i for i, j, _ in m.pairs}
    tr = {t["id"]: t for t in r["truth"]}
    for i in m.unmatched_map:
        f = fr[i]
        tids = [key[(o.view, o.id)] for o in f.observations]
        c = collections.Counter(tids).most_common(1)[0][0]
        if c is None: k = "phantom (no true fruit under masks)"
        elif c in matched_gt: k = "duplicate of a matched fruit"
        else:
            t = tr.get(c)
            d = np.linalg.norm(f.center_base_m - t["center"]) if t else None
            k = "mislocated (true fruit unmatched)"
            print(r["seed"], f.id, "mislocated: dist", round(d, 3) if d is not None else None, "true r", round(t["radius"], 3) if t else None, "map r", round(f.radius_m, 3), f.n_views, [p["fit"][:25] for p in f.per_view.values()], tids)
        kinds[k] += 1
        if k.startswith("dup"):
            g = fr[matched_gt[c]]
            print(r["seed"], f.id, "dup of", g.id, "views", f.views, "vs", g.views, "dist", round(float(np.linalg.norm(f.center_base_m - g.center_base_m)), 3), "radii", round(f.radius_m, 3), round(g.radius_m, 3), tids)
        if k.startswith("phan"):
            print(r["seed"], f.id, "phantom", f.views, f.label, round(f.radius_m, 3), [round(o.score, 2) for o in f.observations], [int(o.area_px) for o in f.observations])
print(kinds, "precision", n_m / n_map, "recall", n_m / n_gt)
