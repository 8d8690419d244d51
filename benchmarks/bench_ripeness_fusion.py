"""Where ripe fruit are lost to ripeness, on tuning plants: the first look of each plant (the shipped
pipeline, quarter-sphere views, as `p2ag eval harvest` takes it), every observation with its classifier
features and probabilities, the true fruit under its mask, that fruit's class and coloured share, and
which true fruit are ripe and reachable. Then the map's fused ripeness and the pick gate replayed on
those observations, for ripeness-fusion rules and gate values.

    .venv/bin/python benchmarks/bench_ripeness_fusion.py --seed 200 --plants 60 [--depth ideal]
        [--cache-only] [--classifier FILE] [--diagnose] [--gate-only] [--section TITLE]

Step 1 caches out/bench/ripeness_looks_{depth}_{seed}_{plants}.pkl (reused when present). Step 2
fuses the cached observations with the map of this checkout and counts, over the true fruit:
ripe reachable fruit whose map fruit passes the label and the gate (kept), and non-ripe fruit
that pass (would be wrong picks). ``--classifier`` re-labels the cached observations with another model
(computed from the cached features); ``--diagnose`` lists, for the gate 0.60 / 0.20, each ripe reachable
fruit that is lost and each non-ripe map fruit that would pass; ``--missed`` counts the true fruit missing
from the map (never segmented in any view, or detected but left out). Tuning plants only: the script refuses the held-out 4000..4019.
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "out" / "bench"

import numpy as np  # noqa: E402


def cache_looks(depth: str, seed: int, plants: int) -> Path:
    path = OUT / f"ripeness_looks_{depth}_{seed}_{plants}.pkl"
    if path.exists():
        return path
    from p2ag.decision.grasp import GraspPlanner
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import ground_truth
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.robot import SimRobot
    from p2ag.sim.scene import SimWorld

    pipe = sim_pipeline()
    cfg = HarvestConfig(depth_mode=depth)
    out = []
    for s in range(seed, seed + plants):
        with SimWorld(generate_plant(s), scene_seed=s) as world:
            robot = SimRobot(world, cfg, seed=s)
            vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
            planner = GraspPlanner(robot.grasp_config)
            gt = ground_truth(robot, planner, {v.name: v.eye_base_m for v in vps})
            spec = {f.id: f for f in world.plant.fruits}
            views = []
            for vp in vps:
                robot.move_camera(vp.T_base_cam)
                frame = robot.capture()
                res = pipe.process(frame, view=vp.name, keep_masks=True)
                feats = pipe.classifier.features(frame.rgb, res.instances) if len(res.instances) else np.zeros((0, 0))
                ids = robot.render_of(frame).instance_ids
                true_ids = []
                for o in res.observations:
                    vals = ids[o.mask]
                    cnt = np.bincount(vals.astype(np.int64)) if vals.size else np.zeros(1, int)
                    b = int(np.argmax(cnt))
                    true_ids.append(b if b != 0 and cnt[b] >= 0.5 * vals.size else None)
                    o.mask = None
                    o.not_mapped = None
                views.append({"name": vp.name, "T": frame.T_base_cam, "camera": frame.camera, "obs": res.observations,
                              "features": feats, "true_ids": true_ids})
            truth = [{"id": g.id, "cls": g.cls, "center": g.center, "radius": g.radius, "ripe_reachable": g.ripe_reachable,
                      "share": float(spec[g.id].coloured_share), "maturity": float(spec[g.id].maturity)} for g in gt]
            out.append({"seed": s, "views": views, "truth": truth})
        print(f"  looked at plant {s}", flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(out))
    return path


def reclassify(recs: list, model_path: Path) -> None:
    """Replace every cached observation's label and probabilities by ``model_path``'s on the cached
    features (the same feature set as the cached pipeline's classifier)."""
    from p2ag import LABELS
    from p2ag.classification import RipenessClassifier

    clf = RipenessClassifier.load(model_path)
    for rec in recs:
        for v in rec["views"]:
            if not v["obs"]:
                continue
            P = clf.predict_proba_features(v["features"])
            for o in v["obs"]:
                o.label_probs = {lab: float(p) for lab, p in zip(LABELS, P[o.id])}
                o.label = LABELS[int(np.argmax(P[o.id]))]


def diagnose(recs: list, fused_cut: float = 0.6, view_cut: float = 0.2) -> list[str]:
    """One line per ripe reachable fruit that does not pass (and per non-ripe map fruit that does):
    the map fruit's label, fused p_ripe and each view's p_ripe."""
    import dataclasses

    from p2ag.decision.pick import PickGate

    gate = dataclasses.replace(PickGate(), min_p_ripe=fused_cut, min_view_p_ripe=view_cut)
    lines = []
    for rec in recs:
        fruits, pairs, _ = replay(rec)
        of_truth = {j: i for i, j in pairs}
        for j, t in enumerate(rec["truth"]):
            if not t["ripe_reachable"]:
                continue
            i = of_truth.get(j)
            if i is None:
                seen = sum(tid == t["id"] for v in rec["views"] for tid in v["true_ids"])
                lines.append(f"plant {rec['seed']} fruit {t['id']} share {t['share']:.2f}: not in the map (detections on it: {seen})")
                continue
            f = fruits[i]
            why = "label " + f.label if f.label != "ripe" else gate.reason(f)
            if why is None:
                continue
            views = ", ".join(f"{o.view} {o.label_probs.get('ripe', 0):.2f}" for o in f.observations)
            lines.append(f"plant {rec['seed']} fruit {t['id']} share {t['share']:.2f}: {why}; fused p_ripe "
                         f"{f.label_probs.get('ripe', 0):.2f}; views {views}")
        by_map = {i: rec["truth"][j] for i, j in pairs}
        for i, f in enumerate(fruits):
            t = by_map.get(i)
            if f.label == "ripe" and gate.reason(f) is None and (t is None or not (t["ripe_reachable"] or t["cls"] == "ripe")):
                views = ", ".join(f"{o.view} {o.label_probs.get('ripe', 0):.2f}" for o in f.observations)
                lines.append(f"plant {rec['seed']} WOULD PICK {'no fruit' if t is None else '%s share %.2f id %d' % (t['cls'], t['share'], t['id'])}: "
                             f"fused {f.label_probs.get('ripe', 0):.2f}; views {views}")
    return lines


def missed(recs: list) -> list[str]:
    """Why true fruit are missing from the map: never segmented in any view (no detection has the
    fruit under most of its mask), or detected but left out by the map; by true class."""
    import collections

    c: collections.Counter = collections.Counter()
    for rec in recs:
        fruits, pairs, under = replay(rec)
        matched = {j for _, j in pairs}
        det = collections.Counter(tid for v in rec["views"] for tid in v["true_ids"] if tid is not None)
        for j, t in enumerate(rec["truth"]):
            if j not in matched:
                c[("never segmented" if det.get(t["id"], 0) == 0 else "detected, not in the map", t["cls"])] += 1
    return [f"{k} ({cls}): {n}" for (k, cls), n in sorted(c.items())] + [f"total: {sum(c.values())}"]


def replay(rec: dict, **map_config) -> tuple[list, list, list]:
    """Fuse one cached plant with this checkout's map (as `observe_views` does): the map fruits, the
    (map index, truth index) pairs of `p2ag eval harvest`'s matching, and the true id under each
    map fruit's observations."""
    import copy

    from p2ag.mapping.semantic_map import MapConfig, SemanticMap
    from p2ag.mapping.viewpoints import axes_meeting_point
    from p2ag.sim.oracle import match_to_gt

    centre = axes_meeting_point([v["T"] for v in rec["views"]])
    smap = SemanticMap(MapConfig(roi_center_m=None if centre is None else tuple(float(x) for x in centre), **map_config))
    for v in rec["views"]:
        smap.add(v["name"], copy.deepcopy(v["obs"]), T_base_cam=v["T"], camera=v["camera"])
    fruits = smap.fruits()
    truth = rec["truth"]
    m = match_to_gt([f.center_base_m for f in fruits], [t["center"] for t in truth], [t["radius"] for t in truth])
    key = {(v["name"], o.id): tid for v in rec["views"] for o, tid in zip(v["obs"], v["true_ids"])}
    under = [[key.get((o.view, o.id)) for o in f.observations] for f in fruits]
    return fruits, [(i, j) for i, j, _ in m.pairs], under


def gate_table(recs: list, fused_cuts, view_cuts) -> list[str]:
    """Markdown: for each (fused, least ripe view) pair of ripeness cuts, the ripe reachable fruit whose
    map fruit passes the label and the whole gate, and the non-ripe map fruit (or phantoms) that pass."""
    import dataclasses

    from p2ag.decision.pick import PickGate

    rows = []  # (kind, fused p_ripe, least ripe view's p_ripe, passes the gate's other checks and the label)
    for rec in recs:
        fruits, pairs, _ = replay(rec)
        by_map = {i: rec["truth"][j] for i, j in pairs}
        free = dataclasses.replace(PickGate(), min_p_ripe=0.0, min_view_p_ripe=0.0)
        for i, f in enumerate(fruits):
            t = by_map.get(i)
            kind = "none" if t is None else ("ripe_reachable" if t["ripe_reachable"] else t["cls"])
            probs = [float(o.label_probs.get("ripe", 0.0)) for o in f.observations if o.label_probs]
            ok = f.label == "ripe" and free.reason(f) is None
            rows.append((kind, float(f.label_probs.get("ripe", 0.0)), min(probs) if probs else 0.0, ok))
    n_rr = sum(k == "ripe_reachable" for k, *_ in rows)
    lines = [f"| fused \\ least ripe view | " + " | ".join(f"{v:.2f}" for v in view_cuts) + " |",
             "|---|" + "---|" * len(view_cuts)]
    for fc in fused_cuts:
        cells = []
        for vc in view_cuts:
            kept = sum(1 for k, p, q, ok in rows if ok and k == "ripe_reachable" and p >= fc and q >= vc)
            bad = sum(1 for k, p, q, ok in rows if ok and k not in ("ripe_reachable", "ripe") and p >= fc and q >= vc)
            cells.append(f"{kept} / {bad}")
        lines.append(f"| {fc:.2f} | " + " | ".join(cells) + " |")
    worst = sorted((q for k, p, q, ok in rows if ok and k not in ("ripe_reachable", "ripe")), reverse=True)[:3]
    lines += ["", f"Ripe reachable fruit in the map's truth: {n_rr}; non-ripe map fruit labelled ripe that pass the gate's "
              f"other checks: {sum(1 for k, p, q, ok in rows if ok and k not in ('ripe_reachable', 'ripe'))} (their least ripe "
              f"views' p_ripe, highest first: {', '.join(f'{x:.3f}' for x in worst)})."]
    return lines


def phantom_table(recs: list, label: str = "now", **map_config) -> list[str]:
    """Markdown: the map fruit that match no true fruit, by what lies under their masks."""
    import collections

    kinds: collections.Counter = collections.Counter()
    n_map = n_gt = n_m = 0
    for rec in recs:
        fruits, pairs, under = replay(rec, **map_config)
        n_map, n_gt, n_m = n_map + len(fruits), n_gt + len(rec["truth"]), n_m + len(pairs)
        matched = {rec["truth"][j]["id"] for _, j in pairs}
        done = {i for i, _ in pairs}
        for i, f in enumerate(fruits):
            if i in done:
                continue
            tid = collections.Counter(under[i]).most_common(1)[0][0]
            kind = "no fruit under its masks" if tid is None else ("a fruit already in the map (duplicate)" if tid in matched
                                                                   else "a fruit placed too far from its centre")
            kinds[(kind, f.n_views)] += 1
    cells = {k: kinds.get(k, 0) for k in sorted(kinds)}
    return [f"| {label} | {n_map} | {n_gt} | {n_m} | {n_m / max(n_map, 1):.3f} | {n_m / max(n_gt, 1):.3f} | "
            f"{sum(c for (k, nv), c in kinds.items() if k.startswith('no fruit') and nv == 1)} | "
            f"{sum(c for (k, nv), c in kinds.items() if k.startswith('no fruit') and nv > 1)} | "
            f"{sum(c for (k, nv), c in kinds.items() if 'duplicate' in k)} | {sum(c for (k, nv), c in kinds.items() if 'too far' in k)} |"]


PHANTOM_HEAD = ["| map | map fruit | true fruit | matched | precision | recall | unmatched: no fruit under its masks, 1 view | "
                "same, 2+ views | duplicates | placed too far |", "|---|---|---|---|---|---|---|---|---|---|"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--plants", type=int, default=60)
    ap.add_argument("--depth", default="ideal")
    ap.add_argument("--cache-only", action="store_true")
    ap.add_argument("--classifier", type=Path, default=None, help="re-label the cached observations with this model (same feature set)")
    ap.add_argument("--missed", action="store_true", help="count the true fruit missing from the map: never segmented, or dropped")
    ap.add_argument("--diagnose", action="store_true", help="list the ripe reachable fruit the gate 0.60 / 0.20 loses, and what it would wrongly pass")
    ap.add_argument("--map-before", default=None, help="KEY=VALUE: the map table's *before* row uses this MapConfig value")
    ap.add_argument("--gate-only", action="store_true", help="only the pick gate's table (no map precision / recall table)")
    ap.add_argument("--section", default=None, help="write the tables into this section of docs/RESULTS.md")
    ap.add_argument("--note", action="append", default=[], help="with --section: a note under the tables (repeatable)")
    ap.add_argument("--fused-cuts", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8],
                    help="the gate table's rows: fused ripe probability cuts")
    args = ap.parse_args()
    if args.seed < 4020 and args.seed + args.plants > 4000:
        raise SystemExit("bench_ripeness_fusion: plants 4000..4019 are held out")
    path = cache_looks(args.depth, args.seed, args.plants)
    print(path)
    if args.cache_only:
        return 0
    recs = pickle.loads(path.read_bytes())
    if args.classifier is not None:
        reclassify(recs, args.classifier)
    if args.diagnose:
        print("\n".join(diagnose(recs)))
        return 0
    if args.missed:
        print("\n".join(missed(recs)))
        return 0
    rng = f"{args.seed}..{args.seed + args.plants - 1}"
    cmd = " ".join(sys.argv[1:sys.argv.index("--section")] if "--section" in sys.argv else sys.argv[1:])
    clf = f"`ripeness_simcam_lr.npz`, the cached observations re-labelled by `{args.classifier}`" if args.classifier else "`ripeness_simcam_lr.npz`"
    body = [f"`benchmarks/bench_ripeness_fusion.py {cmd}`: the first look of tuning plants "
            f"{rng} ({args.depth} depth, the shipped pipeline: YOLACT + {clf}, quarter-sphere views), "
            "cached once, fused by this checkout's map and matched to the truth as `p2ag eval harvest` matches its first look.",
            "", "Pick gate: each cell is *ripe reachable fruit whose map fruit passes / non-ripe map fruit (half-ripe, green, "
            "rotten, or no fruit) that pass*, for the fused ripe probability cut (rows) and the least ripe view's cut "
            "(columns); a fruit must also be labelled ripe and pass the gate's other checks (support: two views, or one "
            "detection scoring >= 0.9 with depth over 80 % of its mask; a radius the gripper holds).", ""]
    body += gate_table(recs, tuple(args.fused_cuts), (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5))
    if not args.gate_only:
        if args.map_before:
            key, _, val = args.map_before.partition("=")
            before = {key: float(val)}
            what = f"before (`MapConfig.{key}` {val}) and now (this checkout's `MapConfig`)"
        else:
            before, what = {"min_single_view_score": 0.0}, "before (no single-view score rule) and now (`MapConfig.min_single_view_score` 0.4)"
        body += ["", f"Map precision and recall, {what}:",
                 "", *PHANTOM_HEAD, *phantom_table(recs, "before", **before), *phantom_table(recs, "now")]
    text = "\n".join(body)
    print(text)
    if args.section:
        sys.path.insert(0, str(HERE))
        from results_md import machine_line, update_section

        notes = "\n\n" + "\n".join(f"- {n}" for n in args.note) if args.note else ""
        update_section(args.section, machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min).\n\n" + text + notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
