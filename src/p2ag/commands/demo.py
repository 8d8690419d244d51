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

import time
from pathlib import Path
from typing import Any

import numpy as np

from p2ag.choices import PERCEPTIONS
from p2ag.decision.pick import default_pick_model
from p2ag.errors import InputError
from p2ag.evaluation.trial import run_trial
from p2ag.harvest.outputs import CycleRecording, write_cycle_outputs
from p2ag.io.atomic import write_json
from p2ag.pipeline import load_classifier, resolve_segmenter_name
from p2ag.sim.plant import generate_plant
from p2ag.sim.config import HarvestConfig, sim_pipeline
from p2ag.sim.perception import perception_description
from p2ag.sim.scene import SimWorld


def run_demo(out: Path, seed: int = 0, depth_mode: str = "ideal", perception: str = "auto",
             rerun_path: Path | None = None, foxglove: str | None = None, foliage: str = "normal",
             viewpoints: str = "quarter-sphere", max_views: int | None = None) -> dict[str, Any]:
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("--out must be a folder", out)
    live = None
    if foxglove is not None:
        from p2ag.io.foxglove_live import FoxgloveLive, parse_address

        live = FoxgloveLive(*parse_address(foxglove))
    recording = CycleRecording(rerun_path) if rerun_path is not None else None
    t_start = time.perf_counter()
    note = ""
    if perception == "auto":
        if resolve_segmenter_name("auto") in ("yolact", "yolact-int8") and load_classifier(None) is not None:
            perception = "pipeline"
        else:
            perception = "gt"
            note = ("  (no shipped YOLACT model and ripeness classifier pair yet: the classical segmenter finds few of the "
                    "simulated fruit, so the demo uses the renderer's masks and labels; --perception pipeline forces the pipeline)")
    if perception not in PERCEPTIONS:
        raise InputError(f"--perception must be auto, pipeline or gt, got {perception!r}")
    pipe = sim_pipeline() if perception == "pipeline" else None
    description = perception_description(perception, pipe)
    model = default_pick_model()
    cfg = HarvestConfig(depth_mode=depth_mode, max_cycles=8, foliage=foliage, viewpoints=viewpoints, max_views=max_views)
    plant = generate_plant(seed, foliage=foliage)
    first: dict[str, Any] = {}

    def on_look(cycle: int, look: Any, choice: Any) -> None:
        if cycle == 0:
            first["look"], first["plan"] = look, choice.plan
        if recording is not None:
            recording.log(cycle, look, choice.plan)
        if live is not None:
            live.log_cycle(look, choice.plan)

    lines: list[str] = []

    def on_cycle(rec: Any) -> None:
        p = rec.plan
        if p.pick:
            o = rec.outcome or {}
            lines.append(f"  cycle {rec.cycle}: map {rec.n_map} fruit -> pick fruit {p.fruit_id} (p = {p.probability:.2f}, "
                         f"approach from {p.viewpoint or 'the base'}): {o.get('reason', '?')}")
        else:
            lines.append(f"  cycle {rec.cycle}: map {rec.n_map} fruit -> no pick ({p.reason})")

    try:
        with SimWorld(plant, scene_seed=seed) as world:
            trial = run_trial(seed, model, perception, cfg, mode="map", pipeline=pipe, world=world, on_cycle=on_cycle,
                              on_look=on_look)
    except BaseException:
        if recording is not None:
            recording.abort()
        if live is not None:
            live.abort()
        raise
    if recording is not None:
        recording.close()
    if live is not None:
        live.close()
    look, plan = first["look"], first["plan"]
    fruits = look.semantic_map.fruits()
    write_cycle_outputs(out, look, plan, {"pick_model": model.name, "perception": description},
                        title=f"plant {seed}: {len(fruits)} fruits in the map (size = fitted radius)")
    rec = trial.to_json(with_pick_rows=False)
    write_json(out / "harvest.json", rec)
    gt_counts: dict[str, int] = {}
    for f in plant.fruits:
        gt_counts[f.cls] = gt_counts.get(f.cls, 0) + 1
    pos_err = rec["map"]["pos_err_m"] if rec["map"] else []
    summary = [
        f"p2ag demo: plant {seed} ({plant.variety}), {len(plant.fruits)} fruit: " + ", ".join(f"{n} {k}" for k, n in sorted(gt_counts.items())),
        f"  perception: {description}; depth: {depth_mode}; pick model: {model.name}" + ("\n" + note if note else ""),
        f"  map after the four views: {len(fruits)} fruit, median position error "
        f"{(np.median(pos_err) * 1000 if pos_err else float('nan')):.1f} mm",
        *lines,
        f"  harvest: {rec['successes']} fruit picked in {rec['attempts']} attempt(s) ({rec['picked_ripe_reachable']} of the "
        f"{rec['ripe_reachable']} ripe reachable ones), {rec['knocked_off']} knocked off, {rec['ripe_left']} ripe reachable left",
        f"  wrote {out / 'figure5.png'}, map.json, map.png, plan.json, harvest.json"
        + (f", {rerun_path}" if rerun_path is not None else "") + f" ({time.perf_counter() - t_start:.0f} s)",
    ]
    print("\n".join(summary))
    return rec
