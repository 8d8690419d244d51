"""What ``p2ag batch`` reports, as dataclasses until the JSON edge (``to_json``: docs/FORMATS.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol, Sequence

from p2ag import LABELS
from p2ag.jsontypes import JsonObject


class InputStatus(StrEnum):
    """An input's ``status`` in summary.json (a ``str``: it compares and serialises as its value)."""

    OK = "ok"  # done in this run
    SKIPPED = "skipped"  # finished before with the same files and settings
    ERROR = "error"  # failed; ``error`` holds the one line


def zero_counts() -> dict[str, int]:
    return {lab: 0 for lab in LABELS}


@dataclass
class InputResult:
    """One entry of summary.json's ``inputs``."""

    input: str  # the path as given
    name: str  # OUT/NAME
    status: InputStatus
    error: str | None = None
    frames: int = 0
    fruits: int = 0
    by_label: dict[str, int] = field(default_factory=zero_counts)
    unique_fruits: int | None = None
    unique_by_label: dict[str, int] | None = None
    seconds: float = 0.0

    def __post_init__(self) -> None:
        self.status = InputStatus(self.status)

    def to_json(self) -> JsonObject:
        return {"input": self.input, "name": self.name, "status": self.status.value, "error": self.error, "frames": self.frames,
                "fruits": self.fruits, "by_label": dict(self.by_label), "unique_fruits": self.unique_fruits,
                "unique_by_label": None if self.unique_by_label is None else dict(self.unique_by_label),
                "seconds": round(float(self.seconds), 3)}

    @classmethod
    def from_json(cls, data: JsonObject) -> "InputResult":
        """An entry as :meth:`to_json` wrote it (a manifest's ``result``)."""
        return cls(str(data["input"]), str(data["name"]), InputStatus(data["status"]), data.get("error"),
                   int(data.get("frames", 0)), int(data.get("fruits", 0)), dict(data.get("by_label") or zero_counts()),
                   data.get("unique_fruits"), data.get("unique_by_label"), float(data.get("seconds", 0.0)))


@dataclass
class BatchTotals:
    """summary.json's ``totals``: sums over the inputs that have results (ok and skipped)."""

    inputs: int
    ok: int
    skipped: int
    error: int
    frames: int
    fruits: int
    by_label: dict[str, int]
    unique_fruits: int | None

    @classmethod
    def of(cls, results: Sequence[InputResult]) -> "BatchTotals":
        counted = [r for r in results if r.status in (InputStatus.OK, InputStatus.SKIPPED)]
        uniques = [r.unique_fruits for r in counted if r.unique_fruits is not None]
        count = {s: sum(r.status == s for r in results) for s in InputStatus}
        return cls(len(results), count[InputStatus.OK], count[InputStatus.SKIPPED], count[InputStatus.ERROR],
                   sum(r.frames for r in counted), sum(r.fruits for r in counted),
                   {lab: sum(r.by_label[lab] for r in counted) for lab in LABELS}, sum(uniques) if uniques else None)

    def to_json(self) -> JsonObject:
        return {"inputs": self.inputs, "ok": self.ok, "skipped": self.skipped, "error": self.error, "frames": self.frames,
                "fruits": self.fruits, "by_label": dict(self.by_label), "unique_fruits": self.unique_fruits}


@dataclass
class BatchSummary:
    """summary.json."""

    engine: str
    workers: int
    threads_per_worker: int
    seconds: float
    startup_s: float | None
    inputs: list[InputResult]
    totals: BatchTotals

    def to_json(self) -> JsonObject:
        return {"engine": self.engine, "workers": self.workers, "threads_per_worker": self.threads_per_worker,
                "seconds": round(float(self.seconds), 3), "startup_s": None if self.startup_s is None else round(float(self.startup_s), 3),
                "inputs": [r.to_json() for r in self.inputs], "totals": self.totals.to_json()}


class BatchEvents(Protocol):
    """What the engines tell the driver as inputs go (:class:`p2ag.batch.runner` keeps the progress
    bar, the results and the manifest)."""

    def ready(self) -> None:
        """A worker has its pipeline loaded."""

    def opened(self, index: int, n: int) -> None:
        """Input ``index`` was checked: it holds ``n`` frames."""

    def frame_done(self, index: int) -> None:
        """One more frame of input ``index`` was written."""

    def finished(self, result: InputResult) -> None:
        """Input ``result.name`` is done (ok or error)."""
