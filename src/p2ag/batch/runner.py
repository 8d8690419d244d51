"""``p2ag batch``: many inputs through the ``p2ag run`` pipeline, resumable, with a yield summary.

    OUT/NAME/...              per-frame files of each input, exactly as ``p2ag run`` writes them
    OUT/batch_manifest.json   each finished input: its path, a fingerprint of its files, the settings, its result
    OUT/summary.json|csv|png  per-input counts by ripeness and the totals

Inputs whose manifest entry still matches (same path, files and settings) are skipped unless
``force``; an input that was interrupted is not in the manifest and is done again.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable

from rich.progress import Progress, TaskID

from p2ag.batch.inputs import count_frames, expand_inputs, fingerprint, output_names
from p2ag.batch.results import BatchSummary, BatchTotals, InputResult, InputStatus
from p2ag.batch.summary import write_summary
from p2ag.batch.worker import InputJob, RunSettings
from p2ag.choices import ENGINES, SEGMENTER_CHOICES
from p2ag.errors import InputError
from p2ag.extras import require
from p2ag.io.atomic import write_json
from p2ag.io.jsonfile import read_json
from p2ag.jsontypes import JsonObject

MANIFEST = "batch_manifest.json"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def read_manifest(path: Path) -> dict[str, JsonObject]:
    if not path.exists():
        return {}
    data = read_json(path)
    inputs = data.get("inputs") if isinstance(data, dict) else None
    if not isinstance(inputs, dict):
        raise InputError('not a p2ag batch manifest (no "inputs" object); remove it to start afresh', path)
    return inputs


class _Tracker:
    """The driver's side of the engines' events: progress bar, results and the manifest."""

    def __init__(self, out: Path, jobs: list[InputJob], expected: dict[int, int], manifest: dict[str, JsonObject],
                 entries: dict[int, JsonObject], progress: Progress, task: TaskID):
        self.out, self.jobs, self.expected, self.manifest, self.entries = out, {j.index: j for j in jobs}, expected, manifest, entries
        self.progress, self.task = progress, task
        self.done: dict[int, int] = {j.index: 0 for j in jobs}
        self.results: dict[int, InputResult] = {}
        self.total = sum(expected.values())
        self.ready_at: float | None = None  # when the first worker had its pipeline loaded

    def ready(self) -> None:
        if self.ready_at is None:
            self.ready_at = time.perf_counter()

    def _describe(self) -> None:
        self.progress.update(self.task, total=self.total, description=f"{len(self.results)}/{len(self.jobs)} inputs")

    def opened(self, index: int, n: int) -> None:
        self.total += n - self.expected[index]
        self.expected[index] = n
        self._describe()

    def frame_done(self, index: int) -> None:
        if index in self.results:  # a late message (the local pool's queue may trail its results)
            return
        self.done[index] += 1
        self.progress.advance(self.task)

    def finished(self, result: InputResult) -> None:
        index = next(i for i, j in self.jobs.items() if j.name == result.name)
        self.results[index] = result
        frames = result.frames
        self.progress.advance(self.task, max(0, frames - self.done[index]))
        self.total -= self.expected[index] - frames  # frames an error left undone
        self.expected[index] = self.done[index] = frames
        name = result.name
        if result.status == InputStatus.OK:
            self.manifest[name] = {**self.entries[index], "result": result.to_json()}
        else:
            self.manifest.pop(name, None)
        write_json(self.out / MANIFEST, {"version": 1, "inputs": self.manifest})
        self._describe()


def check_settings(engine: str, workers: int, segmenter: str, settings: RunSettings) -> None:
    if engine not in ENGINES:
        raise InputError(f"must be 'local' or 'ray', got {engine!r}", option="engine")
    if workers < 1:
        raise InputError(f"must be at least 1, got {workers}", option="workers")
    if segmenter not in SEGMENTER_CHOICES:
        raise InputError(f"must be one of {', '.join(SEGMENTER_CHOICES)}, got {segmenter!r}", option="segmenter")
    for p in (settings.model_path, settings.classifier_path):
        if p is not None and not Path(p).is_file():
            raise InputError("model file not found", p)
    if engine == "ray":
        require("ray", "`engine` ray", mentions=("engine",))
    if settings.out_bag:
        require("ros", option="out_bag")
    if settings.rerun:
        require("rerun", option="rerun")


def run_batch(inputs: list[str], out: Path, engine: str = "local", workers: int | None = None, ray_address: str | None = None,
              force: bool = False, settings: RunSettings | None = None,
              log: Callable[[str], None] | None = None) -> BatchSummary:
    """Run every input; returns the summary (also written to OUT/summary.json)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    settings = settings or RunSettings()
    cores = available_cores()
    workers = cores if workers is None else workers
    check_settings(engine, workers, settings.segmenter, settings)
    console = Console(stderr=True)
    say = log or (lambda m: console.print(m, highlight=False, soft_wrap=True))
    if out.exists() and not out.is_dir():
        raise InputError("output path exists and is not a folder", out)
    paths = expand_inputs(inputs)
    if not paths:
        raise InputError("no inputs given (`inputs` PATH [PATH ...])", mentions=("inputs",))
    manifest = read_manifest(out / MANIFEST)
    out.mkdir(parents=True, exist_ok=True)

    records: dict[int, InputResult] = {}
    entries: dict[int, JsonObject] = {}
    jobs: list[InputJob] = []
    for i, (path, name) in enumerate(zip(paths, output_names(paths))):
        entries[i] = {"input": os.path.realpath(path), "fingerprint": fingerprint(path), "settings": settings.to_json()}
        old = manifest.get(name)
        if not force and old and all(old.get(k) == v for k, v in entries[i].items()) and (out / name).is_dir():
            records[i] = InputResult.from_json({**old["result"], "input": str(path), "status": "skipped", "seconds": 0.0})
            say(f"skipped {path}: finished before with the same files and settings (force it to redo it)")
        else:
            jobs.append(InputJob(i, str(path), name, str(out / name)))
    expected = {j.index: count_frames(Path(j.input)) for j in jobs}
    # one thread per CPU slot on a cluster; on this machine (busy workers) x threads = cores
    threads = 1 if (engine == "ray" and ray_address) else max(1, cores // max(1, min(workers, len(jobs))))

    t0 = time.perf_counter()
    with Progress(TextColumn(f"[bold]p2ag batch[/] {engine} x{workers}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("frames {task.description}"), TimeElapsedColumn(), console=console, transient=False) as progress:
        task = progress.add_task(f"0/{len(jobs)} inputs", total=sum(expected.values()))
        tracker = _Tracker(out, jobs, expected, manifest, entries, progress, task)
        if jobs and engine == "local":
            from p2ag.batch.local import run_local

            run_local(jobs, settings, workers, threads, tracker)
        elif jobs:
            from p2ag.batch.ray_engine import run_ray

            progress.update(task, description=f"0/{len(jobs)} inputs (starting Ray)")
            workers = run_ray(jobs, settings, workers, threads, tracker, address=ray_address)
    records.update(tracker.results)
    inputs_out = [records[i] for i in sorted(records)]
    summary = BatchSummary(engine, workers, threads, time.perf_counter() - t0,
                           None if tracker.ready_at is None else tracker.ready_at - t0, inputs_out, BatchTotals.of(inputs_out))
    write_summary(out, summary)
    for r in inputs_out:
        if r.status == InputStatus.ERROR:
            say(f"failed {r.input}: {r.error}")
    t = summary.totals
    say(f"{t.inputs} input(s): {t.ok} ok, {t.skipped} skipped, {t.error} failed; {t.frames} frame(s), "
        f"{t.fruits} fruit: summary in {out / 'summary.json'}")
    return summary
