"""Typed records of a harvest run; ``to_json()`` gives the keys documented in docs/FORMATS.md."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from p2ag.jsontypes import JsonObject
from p2ag.types import HarvestPlan


class PickStatus(StrEnum):
    """What the robot says happened to a plan (a ``str``: it compares and serialises as its value)."""

    PICKED = "picked"
    MISSED = "missed"
    REFUSED = "refused"


PICK_STATUSES = tuple(s.value for s in PickStatus)


@dataclass
class PickReport:
    """What the robot says happened to a plan: ``picked`` (a fruit is in the gripper after the
    retreat), ``missed`` (the arm went but holds nothing) or ``refused`` (the arm did not go, e.g.
    a pose out of reach), with a reason in words."""

    status: PickStatus
    reason: str
    wall_s: float = 0.0
    details: JsonObject = field(default_factory=dict)  # robot-specific extras (JSON-ready)

    def __post_init__(self) -> None:
        if self.status not in PICK_STATUSES:
            raise ValueError(f"pick status must be one of {PICK_STATUSES}, got {self.status!r}")
        self.status = PickStatus(self.status)

    @property
    def picked(self) -> bool:
        return self.status == PickStatus.PICKED

    def to_json(self) -> JsonObject:
        return {"status": self.status.value, "reason": self.reason, "wall_s": round(float(self.wall_s), 3), **self.details}


def plan_summary(plan: HarvestPlan) -> JsonObject:
    """The short form of a plan in a cycle record (``plan.json`` has the full one)."""
    return {"pick": plan.pick, "fruit_id": plan.fruit_id, "probability": round(float(plan.probability), 4),
            "reason": plan.reason, "viewpoint": plan.viewpoint}


@dataclass
class CycleRecord:
    """One cycle of the loop: the look, the decision, and what the robot reported.

    ``outcome`` is the scored outcome an evaluation adds (ground truth: which fruit the target
    was, what came off); a robot without an oracle leaves it None and ``report`` stands alone.
    """

    cycle: int
    n_map: int
    plan: HarvestPlan
    report: PickReport | None
    perception_s: float  # perception + fusion (the robot's compute)
    decision_s: float
    capture_s: float  # moving the camera and capturing (rendering in simulation)
    pick_s: float
    total_s: float
    refused: list[int] = field(default_factory=list)  # targets dropped because the arm could not reach them
    dropped: list[JsonObject] = field(default_factory=list)  # targets dropped at the confirming look, and why
    confirm: JsonObject | None = None  # the last confirming look (Confirmation.to_json())
    crowded: list[JsonObject] = field(default_factory=list)  # candidates with less than 1 cm to spare (Crowding.to_json())
    inspected: list[JsonObject] = field(default_factory=list)  # targeted looks of the cycle (Inspection.to_json())
    outcome: JsonObject | None = None

    def to_json(self) -> JsonObject:
        out = self.outcome
        if out is None and self.report is not None:
            out = {"success": self.report.picked, "reason": self.report.reason}
        if out is not None and self.report is not None:
            out = {**out, "report": self.report.to_json()}
        return {"cycle": self.cycle, "n_map": self.n_map, "plan": plan_summary(self.plan), "outcome": out,
                "refused_targets": list(self.refused),
                "dropped_at_confirming_look": [{"fruit_id": d["fruit_id"], "reason": d["reason"]} for d in self.dropped],
                "confirm": self.confirm, "crowded": list(self.crowded), "inspected": list(self.inspected), "perception_s": self.perception_s, "decision_s": self.decision_s,
                "render_s": self.capture_s, "pick_s": self.pick_s, "total_s": self.total_s}
