"""What one perception cycle leaves on disk, the same for ``p2ag plan`` and ``p2ag demo``:

- ``figure5.png``: the paper's Figure 5 (rows: image, segmentation with labels, depth with 3D
  coordinates and pick probability; one column per view);
- ``map.json`` and ``map.png``: the fused fruits (from above and from the side);
- ``plan.json``: the decision (target, approach viewpoint, pre-grasp and grasp poses in the base
  frame, probability), or ``{"pick": false, "reason": ...}`` for "no pick";

and, with ``--rerun FILE.rrd``, a 3D recording of every cycle (:class:`CycleRecording`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from p2ag.decision.grasp import plan_to_json
from p2ag.harvest.observe import Look
from p2ag.io.atomic import write_image, write_json
from p2ag.io.overlay import figure5
from p2ag.io.rerun_log import RerunRecording, check_rrd_path, log_fruits, log_plan, log_view
from p2ag.jsontypes import JsonValue
from p2ag.types import HarvestPlan

CYCLE_FILES = ("figure5.png", "map.json", "map.png", "plan.json")


def write_cycle_outputs(out: Path, look: Look, plan: HarvestPlan, meta: Mapping[str, JsonValue] | None = None,
                        title: str = "") -> list[Path]:
    """Write the four files of :data:`CYCLE_FILES` into ``out`` (each atomically); returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fruits = look.semantic_map.fruits()
    write_image(out / "figure5.png", figure5(look.captures, fruits))
    look.semantic_map.save(out / "map.json")
    look.semantic_map.draw(out / "map.png", highlight_id=plan.fruit_id,
                           title=title or f"{len(fruits)} fruits in the map (size = fitted radius)")
    write_json(out / "plan.json", plan_to_json(plan, dict(meta or {})))
    return [out / name for name in CYCLE_FILES]


class CycleRecording:
    """A rerun recording of harvest cycles (timeline ``cycle``): every view's image, depth and
    back-projected points under its camera pose (``world/views/NAME``), the map's fruits as
    ellipsoids coloured by ripeness (``world/map/fruits``), the plan's pre-grasp and grasp poses
    (``world/plan``). Written to the file only (renamed into place on :meth:`close`); no viewer."""

    def __init__(self, path: Path):
        check_rrd_path(Path(path))
        self._out = RerunRecording(path)

    def log(self, cycle: int, look: Look, plan: HarvestPlan) -> None:
        rec = self._out.rec
        rec.set_time("cycle", sequence=int(cycle))
        for cap in look.captures:
            log_view(rec, cap.frame, cap.observations, entity=f"world/views/{cap.name}")
        log_fruits(rec, look.semantic_map.fruits())
        log_plan(rec, plan)

    def close(self) -> None:
        self._out.close()

    def abort(self) -> None:
        self._out.abort()

    def __enter__(self) -> "CycleRecording":
        return self

    def __exit__(self, exc_type, *_) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
