"""Update one section of docs/RESULTS.md in place, leaving the others as they are.

    from results_md import update_section, machine_line
    update_section("Classical segmenter", body_markdown)

A section runs from its ``## heading`` line to the next ``## `` heading.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import re
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "RESULTS.md"
HEADER = "# Results\n\nEvery figure here was measured by a script in `benchmarks/`; rerun it to refresh its section.\n"


def machine_description() -> str:
    """Core count, CPU model and Python version of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} CPU cores ({cpu}), Python {sys.version.split()[0]}"


def machine_line() -> str:
    """One line naming the machine, the Python and the date."""
    return f"Measured {_dt.date.today().isoformat()} on {machine_description()}."


def update_section(heading: str, body: str, path: Path = RESULTS) -> None:
    text = path.read_text() if path.exists() else HEADER
    block = f"## {heading}\n\n{body.strip()}\n\n"
    pattern = re.compile(rf"^## {re.escape(heading)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + block
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(text.rstrip("\n") + "\n")
    os.replace(tmp, path)
