"""Tabulate `p2ag eval harvest` reports (JSON) into one section of docs/RESULTS.md: one row per report,
with the loss breakdown, the wrong picks by kind, the map's precision / recall and the cycle time.

    .venv/bin/python benchmarks/harvest_table.py --section "Harvest: ..." --intro "what was run, and how" \\
        LABEL:PLANTS=FILE [LABEL:PLANTS=FILE ...] [--note TEXT ...]

LABEL names the row (the code or model it ran), PLANTS which plants (e.g. `held-out`). The reports are
made by the commands the intro names (`p2ag eval harvest ... --out FILE`); this script only reads them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_harvest_gate import row  # noqa: E402
from bench_harvest_losses import REASONS as LOSS_REASONS  # noqa: E402
from results_md import machine_line, update_section  # noqa: E402


def table(reports: list[tuple[str, str, dict]]) -> list[str]:
    """The markdown table of ``reports`` ((label, plants, eval-harvest report) each): header, rule, one row each."""
    lines = ["| version | plants | depth | success (picked / ripe reachable) | attempts | wrong picks | knocked off | "
             "map precision / recall | " + " | ".join(LOSS_REASONS) + " | wall (s) | cycle s (median) |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(LOSS_REASONS) + "---|---|"]
    for label, plants, rep in reports:
        cyc = (rep.get("cycle_s") or {}).get("total_median")
        lines.append(row(label, plants, rep) + (f" {cyc:.2f} |" if cyc is not None else " - |"))
    return lines


def publish_table(intro: str, reports: list[tuple[str, str, dict]], notes: list[str], section: str,
                  write: bool = True) -> None:
    """:func:`publish` the machine line (with the load average), ``intro`` and the :func:`table` of ``reports``."""
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             intro, "", *table(reports)]
    publish(lines, notes, section, write)


def publish(lines: list[str], notes: list[str], section: str, write: bool = True) -> None:
    """Print ``lines`` with ``notes`` as a list under them and, with ``write``, put them in ``section`` of
    docs/RESULTS.md."""
    text = "\n".join(lines + (["", *[f"- {n}" for n in notes]] if notes else []))
    print(text)
    if write:
        update_section(section, text)
        print(f"updated docs/RESULTS.md: {section}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reports", nargs="+", help="LABEL:PLANTS=FILE")
    ap.add_argument("--section", required=True, help="the heading of the section to write")
    ap.add_argument("--intro", required=True, help="the paragraph above the table: what was run")
    ap.add_argument("--note", action="append", default=[], help="a note under the table (repeatable)")
    ap.add_argument("--no-results", action="store_true", help="print only")
    args = ap.parse_args()
    reports = []
    for spec in args.reports:
        head, sep, path = spec.partition("=")
        if not sep:
            ap.error(f"{spec!r}: expected LABEL:PLANTS=FILE")
        label, _, plants = head.partition(":")
        reports.append((label, plants or "plants", json.loads(Path(path).read_text())))
    lines = [machine_line() + f" Load average {os.getloadavg()[1]:.1f} (5 min) when the table was written.", "",
             args.intro, "", *table(reports)]
    publish(lines, args.note, args.section, write=not args.no_results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
