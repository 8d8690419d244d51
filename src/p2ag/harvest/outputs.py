"""What one perception cycle leaves on disk, the same for ``p2ag plan`` and ``p2ag demo``:

- ``figure5.png``: the paper's Figure 5 (rows: image, segmentation with labels, depth with 3D
  coordinates and pick probability; one column per view);
- ``map.json`` and ``map.png``: the fused fruits (from above and from the side);
- ``plan.json``: the decision (target, approach viewpoint, pre-grasp and grasp poses in the base
  frame, probability), or ``{"pick": false, "reason": ...}`` for "no pick".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from p2ag.decision.grasp import plan_to_json
from p2ag.harvest.observe import Look
from p2ag.io.atomic import write_image, write_json
from p2ag.io.overlay import figure5
from p2ag.types import HarvestPlan

CYCLE_FILES = ("figure5.png", "map.json", "map.png", "plan.json")


def write_cycle_outputs(out: Path, look: Look, plan: HarvestPlan, meta: Mapping[str, Any] | None = None,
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
