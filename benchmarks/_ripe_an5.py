import pickle, sys, dataclasses
import numpy as np
sys.path.insert(0, "src"); sys.path.insert(0, "benchmarks")
from _ripe_analysis import replay, recs
from p2ag.decision.pick import PickGate
g0 = dataclasses.replace(PickGate(), min_p_ripe=0.0, min_view_p_ripe=0.0)
items = []
for r in recs:
    out, m, fr = replay(r, g0)
    matched = set()
    for t, f, why, probs in out:
        matched.add(f.id)
        items.append((t["cls"] if not (t["cls"] == "ripe" and not t["ripe_reachable"]) else "ripe_nr", f, why))
    for f in fr:
        if f.id not in matched:
            items.append(("none", f, "x"))
def stats(f):
    P = np.array([o.label_probs["ripe"] for o in f.observations]); H = np.array([o.label_probs["half_ripe"] for o in f.observations])
    A = np.array([o.area_px * o.score for o in f.observations])
    eps = 1e-3
    L = np.log(np.clip(P, eps, 1-eps) / np.clip(1-P, eps, 1-eps))
    s = np.sort(P)
    return dict(fused=f.label_probs.get("ripe", 0), mn=s[0], mn2=s[1] if len(s) > 1 else s[0], logit_w=float((L*A).sum()/A.sum()),
                logit_sum=float(L.sum()), geo=float(np.exp((np.log(np.clip(P, eps, 1))*A).sum()/A.sum())), n=len(P))
rows = [(c, f, why, stats(f)) for c, f, why in items]
ok = lambda why: why in ("pass",)  # label ripe & gate's other checks
def evalrule(name, fn):
    # threshold sweep: rule value per fruit; find smallest thr such that no non-ripe (half, unripe, rotten, none) passes
    vals = [(c, fn(s), ok(why)) for c, f, why, s in rows]
    bad = [v for c, v, o in vals if o and c not in ("ripe", "ripe_nr")]
    thr = max(bad) if bad else -1e9
    good = sorted([v for c, v, o in vals if o and c == "ripe"], reverse=True)
    n_ok = sum(v > thr for v in good)
    tot = sum(1 for c, *_ in vals if c == "ripe")
    print(f"{name:40s} worst non-ripe {thr:8.3f}  ripe reachable kept {n_ok}/{tot}; next non-ripe values {sorted(bad)[-4:] if bad else []}")
    return thr
evalrule("fused", lambda s: s["fused"])
evalrule("min view", lambda s: s["mn"])
evalrule("fused & min (min(fused, min+0.2))", lambda s: min(s["fused"], s["mn"] + 0.2))
evalrule("second min", lambda s: s["mn2"])
evalrule("logit weighted", lambda s: s["logit_w"])
evalrule("logit sum", lambda s: s["logit_sum"])
evalrule("geo", lambda s: s["geo"])
evalrule("min(fused, 2nd min)", lambda s: min(s["fused"], s["mn2"]))
# current gate count
cur = sum(1 for c, f, why, s in rows if c == "ripe" and ok(why) and s["fused"] >= .7 and s["mn"] >= .5)
bad = sum(1 for c, f, why, s in rows if c not in ("ripe","ripe_nr") and ok(why) and s["fused"] >= .7 and s["mn"] >= .5)
print("current 0.7/0.5:", cur, "wrong", bad, "labelled ripe & other checks ok:", sum(1 for c,f,why,s in rows if c=="ripe" and ok(why)))
print("label not ripe among ripe reachable:", sum(1 for c,f,why,s in rows if c=="ripe" and why=="labelled_not_ripe"))
print("grid fused_thr x min_thr: kept ripe reachable / non-ripe passing")
for ft in (0.5, 0.6, 0.7, 0.8):
    line = []
    for mt in (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5):
        k = sum(1 for c,f,why,s in rows if c=="ripe" and ok(why) and s["fused"]>=ft and s["mn"]>=mt)
        b = sum(1 for c,f,why,s in rows if c not in ("ripe","ripe_nr") and ok(why) and s["fused"]>=ft and s["mn"]>=mt)
        line.append(f"{mt:.2f}:{k}/{b}")
    print(ft, " ".join(line))
print("non-ripe labelled ripe & ok:")
for c,f,why,s in rows:
    if c not in ("ripe","ripe_nr") and ok(why):
        print(" ", c, {k: round(v,3) for k,v in s.items()}, [round(o.label_probs['ripe'],2) for o in f.observations], [o.view for o in f.observations])
