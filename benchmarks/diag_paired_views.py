"""Two classifiers on the same views: every (plant, cycle-0 view, true fruit) that two
``benchmarks/diag_dense_harvest.py`` files share (same view name and mask area, so the same crop),
with each file's p_ripe, grouped by the true class and coloured share (tuning plants only).

    .venv/bin/python benchmarks/diag_paired_views.py BEFORE.json AFTER.json [--cut 0.6]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

BANDS = (("half_ripe", 0.30, 0.80), ("half_ripe", 0.80, 0.90), ("ripe", 0.90, 0.95), ("ripe", 0.95, 0.98), ("ripe", 0.98, 1.01))


def views(path: Path) -> dict:
    out = {}
    for seed, p in json.loads(path.read_text())["plants"].items():
        looks = [lk for lk in p["looks"] if lk["cycle"] == 0]
        for lk in looks[:1]:
            for f in lk["fruits"]:
                if f["gt"] is None or f["cls"] not in ("ripe", "half_ripe") or f["off_cm"] is None or f["off_cm"] > 3.0:
                    continue
                for name, v in f["views"].items():
                    out[(seed, f["gt"], name, v["area"])] = (f["cls"], f["share"], v["p_ripe"])
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--cut", type=float, default=0.6, help="count the views at or above this p_ripe")
    args = ap.parse_args()
    for p in (args.before, args.after):
        if not p.is_file():
            raise SystemExit(f"diag_paired_views: {p}: no such file")
    a, b = views(args.before), views(args.after)
    keys = sorted(set(a) & set(b))
    print(f"| true class | coloured share | views | mean p_ripe before | after | p_ripe >= {args.cut} before | after |")
    print("|---|---|---|---|---|---|---|")
    for cls, lo, hi in BANDS:
        ks = [k for k in keys if a[k][0] == cls and a[k][1] is not None and lo <= a[k][1] < hi]
        if not ks:
            continue
        pa, pb = [a[k][2] for k in ks], [b[k][2] for k in ks]
        print(f"| {cls} | {lo:.2f}-{min(hi, 1.0):.2f} | {len(ks)} | {sum(pa) / len(ks):.3f} | {sum(pb) / len(ks):.3f} | "
              f"{sum(x >= args.cut for x in pa)} | {sum(x >= args.cut for x in pb)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
