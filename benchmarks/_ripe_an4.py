import pickle, sys, collections
import numpy as np
recs = pickle.load(open(sys.argv[1], "rb"))
per = collections.defaultdict(list)
for r in recs:
    tr = {t["id"]: t for t in r["truth"]}
    for v in r["views"]:
        F = v["features"]
        for o, tid, f in zip(v["obs"], v["true_ids"], F):
            if tid is None: continue
            t = tr[tid]
            if t["cls"] not in ("ripe", "half_ripe"): continue
            hh = f[:18]
            per[(r["seed"], tid)].append((v["name"], hh, o.label_probs["ripe"], o.area_px, t))
for cut in (2, 3):
    print("cut bin", cut)
    for cls in ("ripe", "half_ripe"):
        vals = []
        for k, lst in per.items():
            t = lst[0][4]
            if t["cls"] != cls: continue
            g = [float(h[cut:7].sum()) for _, h, _, _, _ in lst]
            vals.append((max(g), t["share"], [round(x, 2) for x in g], [n[:2] for n, *_ in lst]))
        vals.sort()
        mx = np.array([x[0] for x in vals])
        print(cls, len(vals), "quantiles of max-view green frac", np.round(np.quantile(mx, [0, .1, .25, .5, .75, .9, 1]), 3))
        if cls == "ripe": print("  ripe worst:", vals[-8:])
        else: print("  half best:", vals[:10])
