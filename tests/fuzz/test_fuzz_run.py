"""The fuzz suite: every mutated input of tests/fuzz/mutations.py through ``p2ag`` in this process.

Each case must end either rejected (exit 2, one stderr line, no traceback or codec chatter,
nothing new in OUT) or fine (exit 0, strict-JSON outputs, run.json complete); ``expect`` says
which of the two it must be, or that either is acceptable (a damaged file that still decodes).

``P2AG_FUZZ_REPORT=FILE`` writes the tally (fault class -> outcome -> cases) to FILE when the
module ends: docs/RELIABILITY.md quotes it.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

import pytest

from .conftest import assert_fine, assert_rejected, run_main, snapshot, strict_json
from .mutations import CASES, default_args, release_held

TALLY: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
LINES: dict[str, list[str]] = defaultdict(list)  # every error line, for the report


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    path = os.environ.get("P2AG_FUZZ_REPORT")
    if path and TALLY:
        data = {c: dict(sorted(o.items())) for c, o in sorted(TALLY.items())}
        report = {"cases": sum(sum(o.values()) for o in data.values()), "classes": data, "lines": dict(sorted(LINES.items()))}
        Path(path).write_text(json.dumps(report, indent=2) + "\n")


def _frame_names(args: list) -> list[str]:
    frames = Path(args[args.index("--frames") + 1])
    return sorted(p.stem for p in (frames / "rgb").iterdir() if not p.name.startswith("."))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_fuzz_case(case, folder, tmp_path, capfd):
    if case.fault_class == "onnx_metadata":
        pytest.importorskip("onnx", reason="the ONNX cases edit a model with the onnx package (requirements-dev.txt)")
    out = tmp_path / "out"
    try:
        args = case.mutate(folder, out) or default_args(folder, out)
        given = str(args[args.index("--out") + 1]) if "--out" in args else ""
        out_arg = Path(given) if given.strip() else out
        before = snapshot(out_arg)
        cwd_before = sorted(os.listdir()) if case.fault_class == "output_folder" else None
        rc, _, err = run_main(capfd, *args)
    finally:
        release_held()
    outcome = "rejected" if rc == 2 else "fine" if rc == 0 else f"exit {rc}"
    TALLY[case.fault_class][outcome] += 1
    if rc != 0:
        LINES[case.fault_class].append(f"{case.id}: {err.strip()}")
    if case.expect == "reject" or (case.expect == "either" and rc != 0):
        assert_rejected(rc, err, before, out_arg, case.id)
        if cwd_before is not None:
            assert sorted(os.listdir()) == cwd_before, "something was written into the current folder"
    elif args[0] != "run":  # another command's report: strict JSON
        assert rc == 0 and "Traceback" not in err, f"{case.id}: exit {rc}, {err!r}"
        assert strict_json(Path(args[args.index("--out") + 1]))
    else:
        assert_fine(rc, err, out_arg, _frame_names(args), case.id)


def test_the_suite_covers_every_fault_class_with_a_few_hundred_cases():
    classes = {c.fault_class for c in CASES}
    assert {"image_truncated", "image_bitflip", "decompression_bomb", "camera_numbers", "pose", "json_structure",
            "not_a_file", "tiny_frame", "output_folder", "options", "model_file", "depth", "pick_model", "onnx_metadata",
            "coco_file"} <= classes
    assert 250 <= len(CASES) <= 600
    assert len({c.id for c in CASES}) == len(CASES)
