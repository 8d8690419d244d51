"""Harvest metrics: the map against the simulator's ground truth, the pick model, the harvest.

Pure functions over plain arrays and the simulator's :class:`~p2ag.sim.plant.PlantSpec`;
``evaluate_harvest`` (``p2ag eval harvest``) runs the simulated trials and aggregates them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from p2ag.types import Fruit


def gt_radius(radii_m: np.ndarray) -> float:
    """Radius of the sphere standing in for a (slightly flattened) ellipsoid: the mean semi-axis."""
    return float(np.mean(np.asarray(radii_m, float)))


@dataclass
class MapMatch:
    pairs: list[tuple[int, int, float]]  # (map index, gt index, centre distance m)
    unmatched_map: list[int]
    unmatched_gt: list[int]


def match_to_gt(est_centers: Sequence[np.ndarray], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
                gate_abs_m: float = 0.01) -> MapMatch:
    """One-to-one (Hungarian) matching of map fruits to true fruits; a pair counts when the
    estimated centre lies within the true radius + ``gate_abs_m`` of the true centre."""
    E = np.asarray(est_centers, float).reshape(-1, 3)
    G = np.asarray(gt_centers, float).reshape(-1, 3)
    if len(E) == 0 or len(G) == 0:
        return MapMatch([], list(range(len(E))), list(range(len(G))))
    D = np.linalg.norm(E[:, None, :] - G[None, :, :], axis=2)
    gate = np.asarray(gt_radii, float)[None, :] + gate_abs_m
    cost = np.where(D < gate, D, 1e6)
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(i), int(j), float(D[i, j])) for i, j in zip(rows, cols) if cost[i, j] < 1e6]
    mi = {p[0] for p in pairs}
    gi = {p[1] for p in pairs}
    return MapMatch(pairs, [i for i in range(len(E)) if i not in mi], [j for j in range(len(G)) if j not in gi])


def percentile(values: Sequence[float], q: float) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def rate(num: float, den: float) -> float | None:
    return float(num / den) if den else None


def map_metrics(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant map records ``{"n_map", "n_gt", "n_matched", "pos_err_m": [...],
    "radius_err_m": [...], "label_ok": [...]}`` into precision/recall/errors."""
    n_map = sum(r["n_map"] for r in records)
    n_gt = sum(r["n_gt"] for r in records)
    n_vis = sum(r.get("n_gt_visible", r["n_gt"]) for r in records)
    n_m = sum(r["n_matched"] for r in records)
    pos = [e for r in records for e in r["pos_err_m"]]
    rad = [e for r in records for e in r["radius_err_m"]]
    lab = [x for r in records for x in r["label_ok"]]
    return {
        "precision": rate(n_m, n_map),
        "recall": rate(n_m, n_gt),
        "recall_visible": rate(sum(r.get("n_matched_visible", r["n_matched"]) for r in records), n_vis),
        "position_error_mm_median": None if not pos else round(1000 * percentile(pos, 50), 2),
        "position_error_mm_p90": None if not pos else round(1000 * percentile(pos, 90), 2),
        "radius_error_mm_median": None if not rad else round(1000 * percentile(rad, 50), 2),
        "label_accuracy": rate(sum(lab), len(lab)),
        "n_map": n_map, "n_gt": n_gt, "n_gt_visible": n_vis, "n_matched": n_m,
    }


def map_record(fruits: Sequence[Fruit], gt_centers: Sequence[np.ndarray], gt_radii: Sequence[float],
               gt_labels: Sequence[str], gt_visible: Sequence[bool] | None = None) -> tuple[dict[str, Any], MapMatch]:
    m = match_to_gt([f.center_base_m for f in fruits], gt_centers, gt_radii)
    vis = list(gt_visible) if gt_visible is not None else [True] * len(gt_centers)
    rec = {
        "n_map": len(fruits), "n_gt": len(gt_centers), "n_gt_visible": int(sum(vis)), "n_matched": len(m.pairs),
        "n_matched_visible": int(sum(vis[j] for _, j, _ in m.pairs)),
        "pos_err_m": [d for _, _, d in m.pairs],
        "radius_err_m": [abs(fruits[i].radius_m - gt_radii[j]) for i, j, _ in m.pairs],
        "label_ok": [fruits[i].label == gt_labels[j] for i, j, _ in m.pairs],
    }
    return rec, m


def harvest_summary(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-plant harvest trials ``{"attempts", "successes", "wrong_picks", "ripe_left",
    "ripe_reachable", "knocked_off"}``.

    ``success_rate`` is the share of the ripe reachable fruit (at the start) that were picked
    successfully (the issue's target); ``successes`` counts every successful pick, including ripe
    fruit the ground truth had not counted as reachable or graspable (those attempts are also
    ``wrong_picks``); ``success_per_attempt`` is successes per attempt.
    """
    att = sum(t["attempts"] for t in trials)
    suc = sum(t["successes"] for t in trials)
    rr = sum(t["ripe_reachable"] for t in trials)
    prr = sum(t.get("picked_ripe_reachable", 0) for t in trials)
    pickable0 = sum(t.get("pickable_at_start", 0) for t in trials)
    return {
        "pickable_at_start": pickable0,
        "attempts": att,
        "successes": suc,
        "picked_ripe_reachable": prr,
        "success_rate": rate(prr, rr),
        "success_per_attempt": rate(suc, att),
        "wrong_picks": sum(t["wrong_picks"] for t in trials),
        "knocked_off": sum(t.get("knocked_off", 0) for t in trials),
        "ripe_left": sum(t["ripe_left"] for t in trials),
    }


def _median(values: Sequence[float]) -> float | None:
    return percentile(values, 50)


def evaluate_harvest(plants: int, seed: int, depth_mode: str = "ideal", perception: str = "pipeline",
                     model_kind: str | None = None, baseline: bool = True, progress: Any | None = None,
                     model_path: Any | None = None) -> dict[str, Any]:
    """``p2ag eval harvest``: harvest ``plants`` simulated plants (seeds ``seed`` ..) with the map
    and, unless ``baseline`` is False, with the direct baseline; the report of the issue."""
    import time as _time

    from p2ag.decision.pick import PickModel, binary_metrics, default_pick_model
    from p2ag.sim.harvest import HarvestConfig, Perception, harvest_plant

    model = PickModel.load(model_path) if model_path is not None else default_pick_model(model_kind)
    perc = Perception(perception)
    cfg = HarvestConfig(depth_mode=depth_mode)
    t0 = _time.perf_counter()
    trials, base_trials = [], []
    for k in range(plants):
        s = seed + k
        trials.append(harvest_plant(s, model, perc, cfg, mode="map"))
        if baseline:
            base_trials.append(harvest_plant(s, model, perc, cfg, mode="direct"))
        if progress is not None:
            progress(k + 1)
    rows = [r for t in trials for r in t["pick_rows"]]
    y = [r["y"] for r in rows]
    yp = [int(r["p"] >= model.threshold) for r in rows]
    pm = binary_metrics(y, yp)
    cand = [(r["y"], int(r["p"] >= model.threshold)) for r in rows if r["label"] == "ripe"]
    pc = binary_metrics([a for a, _ in cand], [b for _, b in cand])
    cycles = [c for t in trials for c in t["cycles"]]
    report: dict[str, Any] = {
        "plants": plants,
        "seed": seed,
        "depth": depth_mode,
        "perception": perc.description,
        "pick_model_name": model.name,
        "fruits_gt": sum(t["n_fruits"] for t in trials),
        "ripe_reachable": sum(t["ripe_reachable"] for t in trials),
        "map": map_metrics([t["map"] for t in trials]),
        "pick_model": {"accuracy": pm["accuracy"], "precision": pm["precision"], "recall": pm["recall"], "n": pm["n"],
                       "positives": int(sum(y)),
                       "candidates": {"n": pc["n"], "accuracy": pc["accuracy"], "precision": pc["precision"], "recall": pc["recall"]}},
        "harvest": harvest_summary(trials),
        "cycle_s": {
            "perception_median": _median([c["perception_s"] + c["decision_s"] for c in cycles if c["n_map"] or True]),
            "total_median": _median([c["total_s"] for c in cycles]),
            "cycles": len(cycles),
        },
        "wall_s": round(_time.perf_counter() - t0, 1),
        "per_plant": [{k: t[k] for k in ("plant_seed", "n_fruits", "ripe_reachable", "attempts", "successes", "picked_ripe_reachable",
                                         "wrong_picks", "knocked_off", "ripe_left")} for t in trials],
    }
    if baseline:
        report["baseline_direct"] = harvest_summary(base_trials)
        report["baseline_direct"]["per_plant"] = [{k: t[k] for k in ("plant_seed", "attempts", "successes", "picked_ripe_reachable", "wrong_picks", "knocked_off", "ripe_left")}
                                                  for t in base_trials]
    return report


def _resolve_model(pick_model: str):
    from pathlib import Path

    from p2ag.decision.pick import PickModel, default_pick_model

    if pick_model in ("default", "", None):
        return None, None
    if pick_model in ("paper", "extended"):
        return pick_model, None
    p = Path(pick_model)
    PickModel.load(p)  # validate before any work
    return None, p


def run_eval_harvest(out: Any, plants: int, seed: int, depth_mode: str, perception: str, pick_model: str = "default",
                     baseline: bool = True) -> dict[str, Any]:
    """``p2ag eval harvest`` with a progress bar; writes the report atomically to ``out``."""
    from pathlib import Path

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from p2ag.errors import InputError
    from p2ag.io.atomic import write_json

    out = Path(out)
    if out.is_dir():
        raise InputError("--out must be a file name, not a folder", out)
    kind, path = _resolve_model(pick_model)
    with Progress(TextColumn(f"harvesting ({depth_mode} depth)"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants)
        rep = evaluate_harvest(plants, seed, depth_mode, perception, model_kind=kind, model_path=path, baseline=baseline,
                               progress=lambda k: prog.update(task, completed=k))
    write_json(out, rep)
    return rep


def run_bench(out: Any, plants: int, repeats: int, seed: int, depth_mode: str, threads: int = 2) -> dict[str, Any]:
    """``p2ag bench``: render each plant's four views once, then time the per-view stages, the
    fusion and the decision on those saved frames (no rendering or physics in the numbers)."""
    import platform
    import time as _time
    from datetime import datetime, timezone
    from pathlib import Path

    import os

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from p2ag.decision.grasp import GraspPlanner
    from p2ag.decision.pick import decide, default_pick_model
    from p2ag.io.atomic import write_json
    from p2ag.mapping.semantic_map import SemanticMap
    from p2ag.mapping.viewpoints import quarter_sphere_viewpoints
    from p2ag.pipeline import Pipeline
    from p2ag.sim.harvest import VIEW_NAMES, HarvestConfig, HarvestWorld, sim_grasp_config
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld
    from p2ag.types import Frame

    cfg = HarvestConfig(depth_mode=depth_mode)
    pipe = Pipeline.default(threads=threads)
    model = default_pick_model()
    planner = GraspPlanner(sim_grasp_config())
    saved = []
    for k in range(plants):
        s = seed + k
        world = SimWorld(generate_plant(s), scene_seed=s)
        hw = HarvestWorld(world, cfg)
        rng = np.random.default_rng(s)
        vps = quarter_sphere_viewpoints(world.plant.centroid_base_m, radius=cfg.view_radius_m)
        frames = []
        for v in vps:
            res = world.move_camera_to(v.T_base_cam)
            if not res.ok:
                world.set_arm_qpos(res.qpos)
            rr = world.render(cfg.camera, depth_mode, rng)
            frames.append(Frame(rgb=rr.rgb, camera=rr.camera, depth_m=rr.depth_m, T_base_cam=rr.T_base_cam, name=v.name))
        saved.append((frames, {v.name: v.eye_base_m for v in vps}))
        del hw
        world.close()
    stages: dict[str, list[float]] = {k: [] for k in ("segmentation", "classification", "measurement", "fusion", "decision")}
    cycles: list[float] = []
    n_obs = []
    with Progress(TextColumn("timing cycles"), BarColumn(), MofNCompleteColumn(), transient=True) as prog:
        task = prog.add_task("", total=plants * repeats)
        for frames, vpos in saved:
            for r in range(repeats + 1):  # the first round warms up and is not counted
                t0 = _time.perf_counter()
                smap = SemanticMap()
                per = {k: 0.0 for k in stages}
                for fr in frames:
                    res = pipe.process(fr, view=fr.name)
                    for k in ("segmentation", "classification", "measurement"):
                        per[k] += res.timings_s.get(k, 0.0)
                    t1 = _time.perf_counter()
                    smap.add(fr.name, res.observations, T_base_cam=fr.T_base_cam, camera=fr.camera)
                    per["fusion"] += _time.perf_counter() - t1
                t1 = _time.perf_counter()
                fruits = smap.fruits()
                per["fusion"] += _time.perf_counter() - t1
                t2 = _time.perf_counter()
                decide(fruits, model, planner, vpos)
                per["decision"] = _time.perf_counter() - t2
                total = _time.perf_counter() - t0
                if r == 0:
                    continue
                for k in stages:
                    stages[k].append(per[k])
                cycles.append(total)
                n_obs.append(len(smap.observations))
                prog.advance(task)
    seg = type(pipe.segmenter).__name__
    clf = type(pipe.classifier).__name__ if pipe.classifier is not None else "none"
    rep = {
        "what": "median milliseconds per four-view cycle (4 frames: segmentation, classification, measurement summed over the views; fusion = map association + sphere fits; decision = pick model + grasp planning), on saved simulated frames",
        "segmenter": seg, "classifier": clf, "pick_model": model.name, "depth": depth_mode,
        "image_size": list(cfg.image_size), "plants": plants, "repeats": repeats, "threads": threads,
        "stage_ms_median": {k: round(1000 * float(np.median(v)), 2) for k, v in stages.items()},
        "cycle_ms_median": round(1000 * float(np.median(cycles)), 2),
        "cycle_ms_p90": round(1000 * float(np.percentile(cycles, 90)), 2),
        "observations_per_cycle_median": float(np.median(n_obs)),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.python_implementation()} {platform.python_version()}",
        "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M"),
    }
    write_json(Path(out), rep)
    return rep
