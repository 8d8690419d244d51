"""Which fruit the harvest loop picked as ripe, with their true coloured share and what the
classifier said: every attempt of a ``benchmarks/diag_dense_harvest.py`` file (tuning plants).

    .venv/bin/python benchmarks/diag_ripeness_picks.py out/bench/diag_dense_TAG.json [...] [--markdown]

For each attempt: the plant, the true class and coloured share of the target (``p2ag.sim.ripening``:
Laboro's cut, ripe >= 0.90), the map fruit's fused p_ripe, each view's p_ripe (and its mask area in
px), the close-up's p_ripe and the outcome. Then a summary: the half-ripe fruit picked by share band,
and the ripe fruit picked by share and fused p_ripe.
"""

from __future__ import annotations

import argparse
import collections
import json
import re
from pathlib import Path

QUARTER_SPHERE_ELEVATION = {"left": 0, "centre": 0, "right": 0, "top": 40}


def attempts(path: Path) -> list[dict]:
    """One row per attempt (a look whose plan picked) of a diagnosis file."""
    out = []
    for seed, p in json.loads(path.read_text())["plants"].items():
        for lk in p["looks"]:
            oc = lk.get("outcome")
            if not oc:
                continue
            tgt = lk["target_gt"]
            g = p["gt"].get(str(tgt)) if tgt is not None else None
            # the map fruit the loop aimed at: the one matched to the target with the best pick probability
            cands = [f for f in lk["fruits"] if f["gt"] == tgt and f.get("gate") is None and not f.get("blocked")]
            f = max(cands, key=lambda r: r.get("p_pick") or 0.0) if cands else None
            conf = lk.get("confirm") or {}
            out.append({"plant": int(seed), "cycle": lk["cycle"], "gt": tgt, "cls": None if g is None else g["cls"],
                        "share": None if g is None else g.get("share"), "off_cm": None if f is None else f["off_cm"],
                        "fused": None if f is None else f["p_ripe"],
                        "views": [] if f is None else [(v["p_ripe"], v["area"], v["vis"]) for v in f["views"].values()],
                        "close_up": conf.get("p_ripe"), "success": bool(oc.get("success")), "reason": oc.get("reason")})
    return out


def wrong(row: dict) -> bool:
    """An attempt on anything but a ripe fruit (the target's class is what the oracle says)."""
    return row["cls"] != "ripe" or (row["off_cm"] is not None and row["off_cm"] > 3.0)


def markdown(rows: list[dict]) -> str:
    head = ("| plant | true class | coloured share | fused p_ripe | views: p_ripe (mask px) | close-up p_ripe | outcome |\n"
            "|---|---|---|---|---|---|---|")
    lines = [head]
    for r in sorted(rows, key=lambda r: (r["cls"] == "ripe", r["plant"], r["cycle"])):
        views = ", ".join(f"{p:.2f} ({a})" for p, a, _ in r["views"])
        share = "-" if r["share"] is None else f"{r['share']:.3f}"
        fused = "-" if r["fused"] is None else f"{r['fused']:.2f}"
        cu = "-" if r["close_up"] is None else f"{r['close_up']:.2f}"
        lines.append(f"| {r['plant']} | {r['cls'] or 'no fruit'} | {share} | {fused} | {views} | {cu} | {r['reason']} |")
    return "\n".join(lines)


def view_elevation(name: str) -> int | None:
    """A view's elevation in degrees from its name: ``..._e-20`` (NBV, targeted and close looks: about the
    plant centre or the fruit they aim at), or the quarter sphere's (left / centre / right level, top 40)."""
    m = re.search(r"_e([+-]\d+)", name)
    return int(m.group(1)) if m else QUARTER_SPHERE_ELEVATION.get(name)


def by_elevation(paths: list[Path]) -> str:
    """Every view of every cycle's map fruit on a ripe or half-ripe fruit (within 3 cm), its p_ripe by
    share band and by where the camera stood: below (elevation < 0), level (0) or above (> 0); each view of
    a fruit counted once."""
    st: dict = collections.defaultdict(list)
    seen: set = set()  # a view of a fruit counts once, not once per cycle
    for path in paths:
        for seed, p in json.loads(path.read_text())["plants"].items():
            for lk in p["looks"]:
                for f in lk["fruits"]:
                    if f["cls"] not in ("ripe", "half_ripe") or f.get("share") is None or f["off_cm"] is None or f["off_cm"] > 3:
                        continue
                    band = ("half-ripe, share < 0.80" if f["share"] < 0.8 else "half-ripe, share 0.80-0.90") if f["cls"] == "half_ripe" \
                        else ("ripe, share 0.90-0.95" if f["share"] < 0.95 else "ripe, share >= 0.95")
                    for name, v in f["views"].items():
                        e = view_elevation(name)
                        key = (str(path), seed, f["gt"], name, v["area"])
                        if e is not None and key not in seen:
                            seen.add(key)
                            st[(band, "below" if e < 0 else "level" if e == 0 else "above")].append(v["p_ripe"])
    out = ["| fruit | camera | views | mean p_ripe | p_ripe >= 0.60 |", "|---|---|---|---|---|"]
    for k in sorted(st):
        v = st[k]
        out.append(f"| {k[0]} | {k[1]} | {len(v)} | {sum(v) / len(v):.3f} | {sum(x >= 0.6 for x in v)} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--markdown", action="store_true", help="print the attempts as a markdown table")
    ap.add_argument("--by-elevation", action="store_true", help="per-view p_ripe by share band and camera elevation")
    args = ap.parse_args()
    rows = []
    for f in args.files:
        if not f.is_file():
            raise SystemExit(f"diag_ripeness_picks: {f}: no such file")
    if args.by_elevation:
        print(by_elevation(args.files))
        return 0
    for f in args.files:
        rows += attempts(f)
    if args.markdown:
        print(markdown(rows))
    ripe = [r for r in rows if r["cls"] == "ripe"]
    half = [r for r in rows if r["cls"] == "half_ripe"]
    other = [r for r in rows if r["cls"] not in ("ripe", "half_ripe")]
    print(f"attempts {len(rows)}: on ripe {len(ripe)}, half-ripe {len(half)}, other / none {len(other)}")
    if half:
        print("half-ripe attempted, shares:", sorted(r["share"] for r in half))
    if ripe:
        print("ripe attempted, shares:", sorted(r["share"] for r in ripe))
        print("ripe attempted, fused p_ripe:", sorted(r["fused"] for r in ripe if r["fused"] is not None))
        print("ripe attempted, least view p_ripe:", sorted(min(p for p, _, _ in r["views"]) for r in ripe if r["views"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
