"""``OUT/summary.json``, ``summary.csv`` and ``summary.png`` of ``p2ag batch`` (formats: docs/FORMATS.md)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from p2ag import LABELS
from p2ag.io.atomic import atomic_path, write_json
from p2ag.mapping.semantic_map import LABEL_COLOURS

CSV_COLUMNS = ("input", "name", "status", "frames", "fruits", *LABELS, "unique_fruits", "seconds", "error")


def totals(inputs: list[dict[str, Any]]) -> dict[str, Any]:
    """Sums over the inputs that have results (ok and skipped); an error input adds nothing."""
    counted = [r for r in inputs if r["status"] in ("ok", "skipped")]
    uniques = [r["unique_fruits"] for r in counted if r.get("unique_fruits") is not None]
    return {
        "inputs": len(inputs),
        **{status: sum(r["status"] == status for r in inputs) for status in ("ok", "skipped", "error")},
        "frames": sum(r["frames"] for r in counted),
        "fruits": sum(r["fruits"] for r in counted),
        "by_label": {lab: sum(r["by_label"][lab] for r in counted) for lab in LABELS},
        "unique_fruits": sum(uniques) if uniques else None,
    }


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    write_json(out / "summary.json", summary)
    with atomic_path(out / "summary.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in summary["inputs"]:
            w.writerow([r["input"], r["name"], r["status"], r["frames"], r["fruits"], *(r["by_label"][lab] for lab in LABELS),
                        "" if r.get("unique_fruits") is None else r["unique_fruits"], r["seconds"], r["error"] or ""])
    draw_summary(out / "summary.png", summary)


def draw_summary(path: Path, summary: dict[str, Any]) -> None:
    """One bar per input: fruit detections by ripeness (summed over its frames), unique fruits beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary["inputs"]
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.45 * max(len(rows), 1)))
    y = list(range(len(rows)))[::-1]
    left = [0.0] * len(rows)
    segments = [(lab, [r["by_label"][lab] for r in rows]) for lab in LABELS]
    segments.append(("unlabelled", [r["fruits"] - sum(r["by_label"].values()) for r in rows]))
    for lab, values in segments:
        if not any(values):
            continue
        ax.barh(y, values, left=left, color=LABEL_COLOURS.get(lab, LABEL_COLOURS["unknown"]), label=lab.replace("_", "-"))
        left = [a + b for a, b in zip(left, values)]
    for yi, r, x in zip(y, rows, left):
        if r["status"] == "error":
            text = "error (see summary.json)"
        else:
            text = f"{r['frames']} frames" + ("" if r.get("unique_fruits") is None else f", {r['unique_fruits']} unique fruit")
        ax.text(x, yi, "  " + text, va="center", fontsize=8, color="#b00" if r["status"] == "error" else "#333")
    ax.set_yticks(y)
    ax.set_yticklabels([r["name"] for r in rows], fontsize=8)
    ax.set_xlabel("fruit detections (summed over frames)")
    ax.set_xlim(0, max(left + [1.0]) * 1.45)
    t = summary["totals"]
    ax.set_title(f"p2ag batch: {t['fruits']} fruit detections in {t['frames']} frames of {t['inputs']} input(s)", fontsize=10)
    if any(any(v) for _, v in segments):
        ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
