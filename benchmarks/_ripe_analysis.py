import copy, pickle, sys
import numpy as np
sys.path.insert(0, "src")
from p2ag.mapping.semantic_map import MapConfig, SemanticMap
from p2ag.mapping.viewpoints import axes_meeting_point
from p2ag.sim.oracle import match_to_gt
from p2ag.decision.pick import PickGate

recs = pickle.load(open(sys.argv[1], "rb"))
# per-observation table
rows = []
for r in recs:
    tr = {t["id"]: t for t in r["truth"]}
    for v in r["views"]:
        for o, tid in zip(v["obs"], v["true_ids"]):
            t = tr.get(tid)
            rows.append((r["seed"], v["name"], t["cls"] if t else "none", t["share"] if t else -1, o.label_probs.get("ripe", 0), o.label, o.area_px, o.score))
import collections
print("obs by true class -> predicted")
c = collections.Counter((x[2], x[5]) for x in rows)
for k in sorted(c): print(k, c[k])
gate = PickGate()
def replay(r, gate):
    centre = axes_meeting_point([v["T"] for v in r["views"]])
    sm = SemanticMap(MapConfig(roi_center_m=tuple(float(x) for x in centre)))
    for v in r["views"]:
        sm.add(v["name"], copy.deepcopy(v["obs"]), T_base_cam=v["T"], camera=v["camera"])
    fr = sm.fruits()
    truth = r["truth"]
    m = match_to_gt([f.center_base_m for f in fr], [t["center"] for t in truth], [t["radius"] for t in truth])
    out = []
    for i, j, _ in m.pairs:
        f, t = fr[i], truth[j]
        why = "labelled_not_ripe" if f.label != "ripe" else (gate.reason(f) or "pass")
        probs = [round(o.label_probs.get("ripe", 0), 2) for o in f.observations]
        out.append((t, f, why, probs))
    return out, m, fr
for r in recs:
    out, m, fr = replay(r, gate)
    for t, f, why, probs in out:
        if t["ripe_reachable"] or (why == "pass" and t["cls"] != "ripe") or t["cls"] in ("ripe", "half_ripe"):
            print(r["seed"], t["id"], t["cls"], t["ripe_reachable"], t["share"], why, round(f.label_probs.get("ripe", 0), 2), probs, [o.view for o in f.observations])
