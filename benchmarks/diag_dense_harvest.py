"""Why the harvest loop loses the fruit it detects on dense plants: every look of the map loop on
TUNING plants, every map fruit matched to the truth, with what the pick gate and the confirming
look made of it.

    .venv/bin/python benchmarks/diag_dense_harvest.py --seeds 2220 2244 2221 [--foliage dense]
        [--viewpoints nbv] [--max-views 8] [--tag NAME]

    .venv/bin/python benchmarks/diag_dense_harvest.py --seeds ... --rows LABEL=out/bench/diag_dense_TAG.json ...

prints a markdown table of such files (the plants every file holds); with ``--radius-errors`` the map's radius errors
by how well the fruit was seen, with ``--lost`` every ripe reachable fruit lost as not_mapped / too_little_support /
not_graspable with each view's measurements (per-view facts are recorded since 2026-12-24; ``--depth stereo`` runs
the loop with stereo depth). Writes out/bench/diag_dense_{tag}.json: per plant, the losses (``harvest.losses``), the wrong picks,
and for each cycle each map fruit near a true fruit: the true class, ripe reachable or not, the true
and mapped radius, the map label and fused p_ripe, the gate's verdict, the pick model's features and
probability, and each view's area,
visibility, score and p_ripe; the confirming look's drops and the targeted looks. Tuning plants only
(viewpoint tuning 2200..2249): the script refuses the held-out plants (benchmarks/seeds.py).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import held_out  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "out" / "bench"


def size_radius(f) -> float:
    """The larger of a map fruit's fitted radius and its outline radius (the fit's alone before 2026-12-24)."""
    return max(float(f.radius_m), float(getattr(f, "outline_radius_m", None) or 0.0))


def view_truth(robot, look) -> dict:
    """``(view, observation id) -> (true fruit id under its mask or None, that fruit's true visible share in
    the view)``, from the renderer's instance ids (oracle, for diagnosis only); targeted looks' views included."""
    from p2ag.evaluation.visibility import silhouette_px
    from p2ag.sim.oracle import gt_radius

    plant = robot.world.plant
    caps = list(look.captures) + [i.capture for i in getattr(look, "inspections", []) if i.capture is not None]
    out = {}
    for c in caps:
        try:
            ids = robot.render_of(c.frame).instance_ids
        except KeyError:
            continue
        for o, m in zip(c.observations, c.instances.masks):
            vals = ids[m]
            gid, vis = None, None
            if vals.size:
                cnt = np.bincount(vals.astype(np.int64))
                best = int(np.argmax(cnt))
                if best != 0 and cnt[best] >= 0.5 * vals.size:
                    gid = best
                    if best not in robot.removed:
                        full = silhouette_px(robot.hw.fruit_center(best), gt_radius(plant.fruit(best).radii_m),
                                             c.frame.T_base_cam, c.frame.camera)
                        vis = round(min(1.0, int(np.count_nonzero(ids == best)) / full), 3) if full > 0 else None
            out[(o.view, o.id)] = (gid, vis)
    return out


def view_facts(o, placed, truth) -> dict:
    """How one view measured a map fruit: its width, its edge, its own radius estimate and how it was made."""
    p = placed.get(id(o))
    gid, vis = truth.get((o.view, o.id), (None, None))
    enc = getattr(o, "enclosing_radius_m", None)
    return {"w_cm": None if o.width_m is None else round(100 * o.width_m, 2),
            "r_enc_cm": None if enc is None else round(100 * enc, 2), "free": getattr(o, "edge_free_share", None),
            "r_view_cm": None if p is None else round(100 * p.radius, 2), "fit": None if p is None else p.fit,
            "gt_under_mask": gid, "true_vis": vis}


def fruit_row(f, gt_by_id, gid, dec, placed=None, truth=None, shares: dict | None = None) -> dict:
    g = gt_by_id.get(gid) if gid is not None else None
    return {"map_id": f.id, "gt": gid, "cls": None if g is None else g.cls, "ripe_reachable": bool(g and g.ripe_reachable),
            "share": None if g is None or shares is None else shares.get(g.id),
            "r_gt": None if g is None else round(g.radius, 4), "r_map": round(f.radius_m, 4),
            "r_size": round(size_radius(f), 4),
            "off_cm": None if g is None else round(100 * float(np.linalg.norm(f.center_base_m - g.center)), 2),
            "label": f.label, "p_ripe": round(float(f.label_probs.get("ripe", 0.0)), 3), "n_views": f.n_views,
            "gate": None if dec is None else dec.gated.get(f.id), "blocked": None if dec is None else f.id in dec.blocked,
            "p_pick": None if dec is None else round(float(dec.probabilities.get(f.id, 0.0)), 3),
            "features": None if dec is None or f.id not in dec.features else {k: round(float(v), 4) for k, v in dec.features[f.id].items()},
            "views": {v: {"area": round(pv["area_px"]), "vis": None if pv["visibility"] is None else round(pv["visibility"], 3),
                          "score": round(pv["score"], 3), "dfrac": round(pv["valid_depth_frac"], 2),
                          "border": next(o.border_px for o in f.observations if o.view == v),
                          "p_ripe": round(float(next(o.label_probs.get("ripe", 0.0) for o in f.observations if o.view == v)), 3),
                          **(view_facts(next(o for o in f.observations if o.view == v), placed, truth) if placed is not None else {})}
                      for v, pv in f.per_view.items()}}


def unmapped_rows(look, smap, truth, gt, matched_gt, detected) -> list[dict]:
    """Every ripe reachable true fruit that some view detected but no map fruit stands for: each
    observation on it and why the map kept nothing (not mapped, a dropped one-view fruit, or part of a
    map fruit matched to another true fruit)."""
    placed_in = {}
    for f in smap.fruits():
        for o in f.observations:
            placed_in[id(o)] = ("in map fruit", f.id)
    for f in getattr(smap, "dropped", []):
        cfg = smap.config
        pv = list(f.per_view.values())
        why = []
        size = float(getattr(f, "outline_radius_m", None) or f.radius_m)  # the sliver rule's radius (the fit's before 2026-12-24)
        if cfg.drop_single_view_slivers and size <= 0.008 + 5e-4:
            why.append(f"sliver radius {100 * size:.2f} cm")
        if min(v["valid_depth_frac"] for v in pv) < cfg.min_single_view_depth_frac:
            why.append(f"depth on {min(v['valid_depth_frac'] for v in pv):.2f} of the mask")
        if max(v["score"] for v in pv) < cfg.min_single_view_score:
            why.append(f"score {max(v['score'] for v in pv):.2f}")
        for o in f.observations:
            placed_in[id(o)] = ("dropped one-view fruit: " + "; ".join(why), None)
    out = []
    for g in gt:
        if not g.ripe_reachable or g.id in matched_gt or g.id not in detected:
            continue
        obs = []
        for o in smap.observations:
            gid, vis = truth.get((o.view, o.id), (None, None))
            if gid != g.id:
                continue
            where = placed_in.get(id(o), ("not mapped: " + str(o.not_mapped), None))
            obs.append({"view": o.view, "area": round(float(o.area_px)), "score": round(float(o.score), 3),
                        "dfrac": round(o.valid_depth_px / max(float(o.area_px), 1.0), 2), "true_vis": vis,
                        "w_cm": None if o.width_m is None else round(100 * o.width_m, 2),
                        "why": where[0], "map_id": where[1]})
        out.append({"gt": g.id, "r_gt": round(g.radius, 4), "observations": obs})
    return out


def mm(errors: list[float]) -> str:
    return f"{1000 * float(np.median(errors)):.1f}" if errors else "-"


LOST_REASONS = ("not_mapped", "too_little_support", "not_graspable")


def lost_fruit(rows: list[str], seeds: list[int]) -> str:
    """Markdown: every ripe reachable fruit lost as ``not_mapped``, ``too_little_support`` or ``not_graspable``
    (the last look): its true and map radii, and per view the mask's area, the renderer's visible share
    (oracle), the width, the enclosing radius and free edge share (when recorded), the view's own radius and
    how it was made; for a fruit not mapped, each detection on it and why the map kept nothing."""
    out = ["| version | plant | fruit | loss | true r cm | map r cm (size r) | views: area px, true visible share, width cm, "
           "enclosing r cm / free edge share, the view's r cm (how) |", "|---|---|---|---|---|---|---|"]
    for spec in rows:
        label, _, fn = spec.partition("=")
        plants = json.loads(Path(fn).read_text())["plants"]
        for s in seeds:
            p = plants.get(str(s))
            if p is None:
                continue
            for fid, loss in sorted(p["loss_by_fruit"].items(), key=lambda kv: int(kv[0])):
                if loss not in LOST_REASONS:
                    continue
                lk = p["looks"][-1]
                cells, r_map = [], "-"
                for f in lk["fruits"]:
                    if str(f["gt"]) != fid:
                        continue
                    r_map = f"{100 * f['r_map']:.2f}" + (f" ({100 * f['r_size']:.2f})" if "r_size" in f else "")
                    for v, pv in f["views"].items():
                        enc = "" if pv.get("r_enc_cm") is None else f", {pv['r_enc_cm']:.2f} / {pv['free']:.2f}"
                        cells.append(f"{v}: {pv['area']}, {pv.get('true_vis')}, {pv.get('w_cm')}{enc}, {pv.get('r_view_cm')} ({pv.get('fit')})")
                for u in lk.get("unmapped", []):
                    if str(u["gt"]) == fid:
                        cells += [f"{o['view']}: {o['area']}, {o['true_vis']}, {o['w_cm']}, score {o['score']}: {o['why']}"
                                  for o in u["observations"]]
                out.append(f"| {label} | {s} | {fid} | {loss} | {100 * p['gt'][fid]['r']:.2f} | {r_map} | " + "; ".join(cells) + " |")
    return "\n".join(out)


def radius_errors(rows: list[str], seeds: list[int]) -> str:
    """Markdown: the map's radius error (fitted ``radius_m`` and the size: the larger of it and ``outline_radius_m``) over every map fruit of every
    look matched to a true fruit, split by how well the best view saw it (the renderer's visible share; oracle)."""
    out = ["| version | best view's visible share | map fruit (all looks) | fitted radius error, median mm (median abs) | "
           "size radius error, median mm (median abs) |", "|---|---|---|---|---|"]
    for spec in rows:
        label, _, fn = spec.partition("=")
        plants = json.loads(Path(fn).read_text())["plants"]
        groups: dict[str, tuple[list[float], list[float]]] = {"under 0.8": ([], []), "0.8 or more": ([], [])}
        for s in seeds:
            for lk in plants.get(str(s), {}).get("looks", []):
                for f in lk["fruits"]:
                    if f["r_gt"] is None or f["off_cm"] is None or f["off_cm"] > 100 * f["r_gt"] + 1:
                        continue
                    vis = [v["true_vis"] for v in f["views"].values() if v.get("true_vis") is not None]
                    if vis:
                        g = groups["under 0.8" if max(vis) < 0.8 else "0.8 or more"]
                        g[0].append(1000 * (f["r_map"] - f["r_gt"]))
                        g[1].append(1000 * (f.get("r_size", f["r_map"]) - f["r_gt"]))
        for key, (a, b) in groups.items():
            if a:
                out.append(f"| {label} | {key} | {len(a)} | {np.median(a):+.1f} ({np.median(np.abs(a)):.1f}) | "
                           f"{np.median(b):+.1f} ({np.median(np.abs(b)):.1f}) |")
    return "\n".join(out)


def tabulate(rows: list[str], seeds: list[int]) -> str:
    """One markdown row per LABEL=FILE over the plants ``seeds`` that every file holds."""
    import collections

    files = []
    for spec in rows:
        label, _, name = spec.rpartition("=")  # the file is after the last "=" (a label may hold one)
        if not Path(name).is_file():
            raise SystemExit(f"diag_dense_harvest: {name}: no such diagnosis file")
        files.append((label, json.loads(Path(name).read_text())["plants"]))
    keep = [str(s) for s in seeds if all(str(s) in p for _, p in files)]
    out = ["| version | plants | harvest (picked / ripe reachable) | attempts | wrong picks | targeted looks (posed, helped) | "
           "confirming looks taken again from a clear pose | map radius error, median mm (first looks; all looks) | "
           "size radius error, median mm (first looks; all looks) | losses (non-zero) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for label, plants in files:
        tot: collections.Counter = collections.Counter()
        losses: collections.Counter = collections.Counter()
        err_first: list[float] = []
        err_all: list[float] = []
        size_first: list[float] = []
        size_all: list[float] = []
        for s in keep:
            p = plants[s]
            for k in ("ripe_reachable", "picked", "attempts", "wrong_picks"):
                tot[k] += p[k]
            losses.update(p["loss_by_fruit"].values())
            for k, lk in enumerate(p["looks"]):
                err_all += lk.get("radius_abs_err_m", [])
                size_all += lk.get("size_radius_abs_err_m", lk.get("radius_abs_err_m", []))
                if k == 0:
                    err_first += lk.get("radius_abs_err_m", [])
                    size_first += lk.get("size_radius_abs_err_m", lk.get("radius_abs_err_m", []))
                ex = lk.get("extra") or []
                tot["looks"] += len(ex)
                tot["posed"] += sum(i["view"] is not None for i in ex)
                tot["helped"] += sum(bool(i.get("helped")) for i in ex)
                tot["clear_confirm"] += int(bool(lk.get("confirm")) and bool(lk["confirm"].get("second_look")))
        out.append(f"| {label} | {', '.join(keep)} | {100 * tot['picked'] / max(tot['ripe_reachable'], 1):.0f} % ({tot['picked']} / "
                   f"{tot['ripe_reachable']}) | {tot['attempts']} | {tot['wrong_picks']} | {tot['looks']} ({tot['posed']}, {tot['helped']}) | "
                   f"{tot['clear_confirm']} | {mm(err_first)}; {mm(err_all)} | {mm(size_first)}; {mm(size_all)} | " + ", ".join(f"{k} {v}" for k, v in sorted(losses.items())) + " |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", nargs="+", type=int, required=True)
    ap.add_argument("--rows", nargs="*", default=None, help="LABEL=FILE: tabulate these diagnosis files instead of running")
    ap.add_argument("--radius-errors", action="store_true", help="with --rows: the map's radius errors by visibility")
    ap.add_argument("--lost", action="store_true", help="with --rows: the fruit lost as not_mapped / too_little_support / not_graspable")
    ap.add_argument("--foliage", default="dense")
    ap.add_argument("--viewpoints", default="nbv")
    ap.add_argument("--max-views", type=int, default=8)
    ap.add_argument("--depth", default="ideal", help="ideal or stereo")
    ap.add_argument("--tag", default="now")
    ap.add_argument("--pick-model", default=None, help="a pick model JSON file to use instead of the shipped default")
    ap.add_argument("--classifier", default=None, type=Path,
                    help="a ripeness model file to use instead of the simulated camera's shipped one")
    args = ap.parse_args()
    if args.rows is not None:
        print(lost_fruit(args.rows, args.seeds) if args.lost else
              radius_errors(args.rows, args.seeds) if args.radius_errors else tabulate(args.rows, args.seeds))
        return 0
    if any(held_out(s) for s in args.seeds):
        raise SystemExit("diag_dense_harvest: held-out plants (benchmarks/seeds.py) are not for diagnosis")
    from p2ag.decision.pick import PickModel, default_pick_model
    from p2ag.evaluation.trial import run_trial
    from p2ag.io.atomic import write_json
    from p2ag.sim.config import HarvestConfig, sim_pipeline
    from p2ag.sim.oracle import detected_ids, match_to_gt, nearest_gt_id
    from p2ag.sim.plant import generate_plant

    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"diag_dense_{args.tag}.json"
    done = json.loads(path.read_text()) if path.exists() else {"plants": {}}
    model = PickModel.load(args.pick_model) if args.pick_model else default_pick_model()
    if args.classifier is not None and not args.classifier.is_file():
        raise SystemExit(f"diag_dense_harvest: {args.classifier}: no such classifier file")
    pipe = sim_pipeline(classifier=args.classifier)
    cfg = HarvestConfig(foliage=args.foliage, viewpoints=args.viewpoints, max_views=args.max_views, depth_mode=args.depth)
    for s in args.seeds:
        if str(s) in done["plants"]:
            continue
        looks: list[dict] = []
        cycles = []

        def on_cycle(rec):
            cycles.append(rec)

        # the scorer's truth at each cycle is what the loop saw; record the look then
        from p2ag.evaluation import trial as trial_mod

        orig = trial_mod.TrialScorer.on_choice

        def on_choice(self, cycle, look, choice):
            orig(self, cycle, look, choice)
            fruits = look.semantic_map.fruits()
            gt = self.gt
            gt_by_id = {g.id: g for g in gt}
            m = match_to_gt([f.center_base_m for f in fruits], [g.center for g in gt], [g.radius for g in gt])
            by_map = {i: gt[j].id for i, j, _ in m.pairs}
            smap = look.semantic_map
            placed = {id(p.obs): p for t in smap._tracks for p in t}
            truth = view_truth(self.robot, look)
            shares = {fs.id: round(float(fs.coloured_share), 3) for fs in self.robot.hw.world.plant.fruits}
            rows = [fruit_row(f, gt_by_id, by_map.get(i, nearest_gt_id(f.center_base_m, gt)), choice.decision, placed, truth,
                              shares)
                    for i, f in enumerate(fruits)]
            err = [abs(fruits[i].radius_m - gt[j].radius) for i, j, _ in m.pairs]
            err_size = [abs(size_radius(fruits[i]) - gt[j].radius) for i, j, _ in m.pairs]
            looks.append({"cycle": cycle, "n_views": len(look.captures), "target_gt": self.target_gt,
                          "extra": [i.to_json() for i in getattr(look, "inspections", [])], "fruits": rows,
                          "radius_abs_err_m": [round(float(e), 5) for e in err],
                          "size_radius_abs_err_m": [round(float(e), 5) for e in err_size],
                          "unmapped": unmapped_rows(look, smap, truth, gt, {gt[j].id for _, j, _ in m.pairs},
                                                    detected_ids(self.robot, look))})

        trial_mod.TrialScorer.on_choice = on_choice
        try:
            trial = run_trial(s, model, "pipeline", cfg, mode="map", pipeline=pipe, on_cycle=on_cycle)
        finally:
            trial_mod.TrialScorer.on_choice = orig
        share0 = {fs.id: round(float(fs.coloured_share), 3) for fs in generate_plant(s, foliage=cfg.foliage).fruits}
        for rec, lk in zip(cycles, looks):
            lk["dropped"] = [{**d, "gt": nearest_gt_id(np.asarray(d["center_base_m"]), trial.gt)} for d in rec.dropped]
            lk["confirm"] = rec.confirm
            lk["outcome"] = rec.outcome
        done["plants"][str(s)] = {"ripe_reachable": trial.ripe_reachable, "picked": trial.picked_ripe_reachable,
                                  "attempts": trial.attempts, "wrong_picks": trial.wrong_picks,
                                  "wrong_pick_kinds": trial.wrong_pick_counts,
                                  "loss_by_fruit": {str(k): v for k, v in trial.loss_by_fruit.items()},
                                  "rr_ids": trial.ripe_reachable_ids,
                                  "gt": {str(g.id): {"cls": g.cls, "r": round(g.radius, 4), "rr": g.ripe_reachable, "share": share0.get(g.id)} for g in trial.gt},
                                  "looks": looks}
        write_json(path, done)
        p = done["plants"][str(s)]
        print(f"plant {s}: {p['picked']}/{p['ripe_reachable']} wrong {p['wrong_picks']} {p['wrong_pick_kinds']} "
              f"losses {p['loss_by_fruit']}", flush=True)
    tot = {k: sum(p[k] for p in done["plants"].values()) for k in ("ripe_reachable", "picked", "attempts", "wrong_picks")}
    print("total", tot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
