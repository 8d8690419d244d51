"""``OUT/summary.json``, ``summary.csv`` and ``summary.png`` of ``p2ag batch`` (formats: docs/FORMATS.md)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

from p2ag import LABELS
from p2ag.batch.results import BatchSummary, BatchTotals, InputResult, InputStatus
from p2ag.io.atomic import atomic_path, write_json
from p2ag.mapping.semantic_map import LABEL_COLOURS

CSV_COLUMNS = ("input", "name", "status", "frames", "fruits", *LABELS, "unique_fruits", "seconds", "error")


def totals(inputs: Sequence[InputResult]) -> BatchTotals:
    """Sums over the inputs that have results (ok and skipped); an error input adds nothing."""
    return BatchTotals.of(inputs)


def write_summary(out: Path, summary: BatchSummary) -> None:
    write_json(out / "summary.json", summary.to_json())
    with atomic_path(out / "summary.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in summary.inputs:
            w.writerow([r.input, r.name, r.status.value, r.frames, r.fruits, *(r.by_label[lab] for lab in LABELS),
                        "" if r.unique_fruits is None else r.unique_fruits, round(float(r.seconds), 3), r.error or ""])
    draw_summary(out / "summary.png", summary)


def draw_summary(path: Path, summary: BatchSummary) -> None:
    """One bar per input: fruit detections by ripeness (summed over its frames), unique fruits beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary.inputs
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.45 * max(len(rows), 1)))
    y = list(range(len(rows)))[::-1]
    left = [0.0] * len(rows)
    segments = [(lab, [r.by_label[lab] for r in rows]) for lab in LABELS]
    segments.append(("unlabelled", [r.fruits - sum(r.by_label.values()) for r in rows]))
    for lab, values in segments:
        if not any(values):
            continue
        ax.barh(y, values, left=left, color=LABEL_COLOURS.get(lab, LABEL_COLOURS["unknown"]), label=lab.replace("_", "-"))
        left = [a + b for a, b in zip(left, values)]
    for yi, r, x in zip(y, rows, left):
        if r.status == InputStatus.ERROR:
            text = "error (see summary.json)"
        else:
            text = f"{r.frames} frames" + ("" if r.unique_fruits is None else f", {r.unique_fruits} unique fruit")
        ax.text(x, yi, "  " + text, va="center", fontsize=8, color="#b00" if r.status == InputStatus.ERROR else "#333")
    ax.set_yticks(y)
    ax.set_yticklabels([r.name for r in rows], fontsize=8)
    ax.set_xlabel("fruit detections (summed over frames)")
    ax.set_xlim(0, max(left + [1.0]) * 1.45)
    t = summary.totals
    ax.set_title(f"p2ag batch: {t.fruits} fruit detections in {t.frames} frames of {t.inputs} input(s)", fontsize=10)
    if any(any(v) for _, v in segments):
        ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
