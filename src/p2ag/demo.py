"""``p2ag demo``: a simulated plant, the four views, the map, the plan and the harvest.

It builds a procedural plant in the MuJoCo greenhouse, looks at it from the quarter sphere
(left, centre, right, top), runs the per-view pipeline, fuses the semantic map, decides with the
shipped pick model, plans the grasp, and lets the simulated arm pick until "no pick". It writes

- ``figure5.png``: the paper's Figure 5 as a grid (rows: original image, segmentation with
  labels, depth with 3D coordinates and pick probability; columns: left, centre, right, top),
- ``map.json`` and ``map.png`` (top and side view of the fused fruits),
- ``plan.json`` (the first decision: target, viewpoint, poses, probability),
- ``harvest.json`` (every cycle of the harvest and its outcome),

and prints a short summary. The perception (``auto``) is the default pipeline (``p2ag run``'s) once
the YOLACT segmenter and the ripeness classifier are shipped; until then the renderer's true masks
and labels, and it says so (``perception="pipeline"`` forces the pipeline).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np


def _depth_picture(depth_m: np.ndarray) -> np.ndarray:
    import cv2

    d = np.asarray(depth_m, np.float32)
    valid = np.isfinite(d) & (d > 0)
    out = np.zeros(d.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(d[valid], [2, 98])
        norm = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
        col = cv2.applyColorMap((255 * (1 - norm)).astype(np.uint8), cv2.COLORMAP_TURBO)
        out = cv2.cvtColor(col, cv2.COLOR_BGR2RGB)
        out[~valid] = 0
    return out


def figure5(captures: list[Any], fruits: list[Any], scale: float = 0.75) -> np.ndarray:
    """The Figure-5 grid: 3 rows x len(captures) columns."""
    import cv2

    from p2ag.io.overlay import draw_overlay

    fruit_of = {}
    for f in fruits:
        for o in f.observations:
            fruit_of[id(o)] = f
    rows: list[list[np.ndarray]] = [[], [], []]
    for cap in captures:
        rr = cap.render
        rgb = rr.rgb
        masks = cap.instances.masks
        rows[0].append(rgb)
        rows[1].append(draw_overlay(rgb, cap.observations, masks=masks, show_text=False) if len(cap.observations) else rgb.copy())
        extras = {}
        for o in cap.observations:
            f = fruit_of.get(id(o))
            if f is not None:
                p = f.pick_probability
                extras[o.id] = f"fruit {f.id}" + ("" if p is None else f" pick {p:.2f}")
        depth_obs = [o for o in cap.observations]
        rows[2].append(draw_overlay(_depth_picture(rr.depth_m), depth_obs, masks=None, extras=extras, alpha=0.0))
    h, w = captures[0].render.rgb.shape[:2]
    tiles = []
    for r, row in enumerate(rows):
        line = []
        for c, img in enumerate(row):
            img = cv2.resize(img, (int(w * scale), int(h * scale)), interpolation=cv2.INTER_AREA)
            label = f"{captures[c].name}" if r == 0 else ("segmentation + labels" if r == 1 else "depth, xyz (base) + pick p")
            cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            line.append(img)
        tiles.append(np.concatenate(line, axis=1))
    return np.concatenate(tiles, axis=0)


def run_demo(out: Path, seed: int = 0, depth_mode: str = "ideal", perception: str = "auto") -> dict[str, Any]:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from p2ag.decision.grasp import plan_to_json
    from p2ag.decision.pick import default_pick_model
    from p2ag.errors import InputError
    from p2ag.io.atomic import write_image, write_json
    from p2ag.pipeline import load_classifier
    from p2ag.sim.harvest import HarvestConfig, Perception, harvest_plant
    from p2ag.sim.plant import generate_plant
    from p2ag.sim.scene import SimWorld

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("--out must be a folder", out)
    t_start = time.perf_counter()
    note = ""
    if perception == "auto":
        from p2ag.pipeline import resolve_segmenter_name

        if resolve_segmenter_name("auto") == "yolact" and load_classifier(None) is not None:
            perception = "pipeline"
        else:
            perception = "gt"
            note = ("  (no shipped YOLACT model and ripeness classifier pair yet: the classical segmenter finds few of the "
                    "simulated fruit, so the demo uses the renderer's masks and labels; --perception pipeline forces the pipeline)")
    if perception not in ("pipeline", "gt"):
        raise InputError(f"--perception must be auto, pipeline or gt, got {perception!r}")
    perc = Perception(perception)
    model = default_pick_model()
    cfg = HarvestConfig(depth_mode=depth_mode, max_cycles=8)
    plant = generate_plant(seed)
    world = SimWorld(plant, scene_seed=seed)
    first: dict[str, Any] = {}

    def on_look(cycle: int, lk: Any, dec: Any, plan: Any) -> None:
        if cycle == 0:
            first["look"], first["plan"] = lk, plan

    lines: list[str] = []

    def on_cycle(c: dict[str, Any]) -> None:
        p = c["plan"]
        if p["pick"]:
            o = c["outcome"] or {}
            lines.append(f"  cycle {c['cycle']}: map {c['n_map']} fruit -> pick fruit {p['fruit_id']} (p = {p['probability']:.2f}, "
                         f"approach from {p['viewpoint'] or 'the base'}): {o.get('reason', '?')}")
        else:
            lines.append(f"  cycle {c['cycle']}: map {c['n_map']} fruit -> no pick ({p['reason']})")

    try:
        rec = harvest_plant(seed, model, perc, cfg, mode="map", on_cycle=on_cycle, world=world, on_look=on_look)
    finally:
        world.close()
    lk, plan = first["look"], first["plan"]
    smap = lk.semantic_map
    fruits = smap.fruits()
    out.mkdir(parents=True, exist_ok=True)
    write_image(out / "figure5.png", figure5(lk.captures, fruits))
    smap.save(out / "map.json")
    smap.draw(out / "map.png", highlight_id=plan.fruit_id, title=f"plant {seed}: {len(fruits)} fruits in the map (size = fitted radius)")
    write_json(out / "plan.json", plan_to_json(plan, {"pick_model": model.name, "perception": perc.description}))
    rec.pop("pick_rows", None)
    write_json(out / "harvest.json", rec)
    gt_counts: dict[str, int] = {}
    for f in plant.fruits:
        gt_counts[f.cls] = gt_counts.get(f.cls, 0) + 1
    summary = [
        f"p2ag demo: plant {seed} ({plant.variety}), {len(plant.fruits)} fruit: " + ", ".join(f"{n} {k}" for k, n in sorted(gt_counts.items())),
        f"  perception: {perc.description}; depth: {depth_mode}; pick model: {model.name}" + ("\n" + note if note else ""),
        f"  map after the four views: {len(fruits)} fruit, median position error "
        f"{(np.median(rec['map']['pos_err_m']) * 1000 if rec['map']['pos_err_m'] else float('nan')):.1f} mm",
        *lines,
        f"  harvest: {rec['successes']} fruit picked in {rec['attempts']} attempt(s) ({rec['picked_ripe_reachable']} of the "
        f"{rec['ripe_reachable']} ripe reachable ones), {rec['knocked_off']} knocked off, {rec['ripe_left']} ripe reachable left",
        f"  wrote {out / 'figure5.png'}, map.json, map.png, plan.json, harvest.json ({time.perf_counter() - t_start:.0f} s)",
    ]
    print("\n".join(summary))
    return rec
