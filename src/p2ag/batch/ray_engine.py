"""``--engine ray``: Ray actors, each holding one InputWorker (one Pipeline, one ONNX session).

The driver hands each idle actor an input and then steps it frame by frame
(``open`` -> ``frame(i)`` x n -> ``finish``), so the progress bar moves per frame without a
queue actor, and a frame's bytes never travel: an actor reads the input from storage every node
sees and writes the per-frame files there; only small counts come back. Why actors and not Ray
Data: see docs/SCALING.md.

Usage stats are off (``RAY_USAGE_STATS_ENABLED=0``, set before ray is imported), the dashboard
is off and workers' logs are not copied to the driver: nothing tries to leave the machine.
"""

from __future__ import annotations

import logging
import os
import re
from collections import deque
from typing import Any

os.environ["RAY_USAGE_STATS_ENABLED"] = "0"

import ray  # noqa: E402
from ray.exceptions import RayActorError  # noqa: E402

from p2ag.batch.results import BatchEvents, InputResult  # noqa: E402
from p2ag.batch.worker import InputJob, InputWorker, RunSettings, result_record  # noqa: E402

ACTOR_DIED = "p2ag: error: the Ray worker died (killed, out of memory or its node left) while on this input"


def actor_error_line(exc: BaseException) -> str:
    """ACTOR_DIED, with the Python error that killed the actor when Ray reports one (say, p2ag missing on a node)."""
    causes = [ln.strip() for ln in str(exc).splitlines() if re.match(r"^\s*[A-Za-z_.]*(Error|Exception): ", ln)]
    return ACTOR_DIED if not causes else f"{ACTOR_DIED}: {causes[-1]} (is the same p2ag installed on every node?)"


@ray.remote(num_cpus=1)
class RayInputWorker:
    """An InputWorker in a Ray actor; the methods are its three steps."""

    def __init__(self, settings: RunSettings, threads: int):
        self.worker = InputWorker(settings, threads)
        self.worker.prepare()

    def open(self, job: InputJob) -> int | InputResult:
        return self.worker.open(job)

    def frame(self, i: int) -> InputResult | None:
        return self.worker.frame(i)

    def finish(self) -> InputResult:
        return self.worker.finish()


def start_ray(workers: int, address: str | None) -> None:
    """Join the cluster at ``address`` (``auto`` or HOST:PORT), or start a local one of ``workers`` CPUs."""
    kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
                                  configure_logging=True)
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(address="local", num_cpus=workers, **kwargs)  # "local": a new cluster, never one found on the machine


def run_ray(jobs: list[InputJob], settings: RunSettings, workers: int, threads: int, events: BatchEvents,
            address: str | None = None) -> int:
    """Run ``jobs`` on ``workers`` actors, telling ``events`` (ready, opened, frame_done, finished) as they go.

    Returns the number of actors (fewer than ``workers`` when the cluster has fewer CPUs)."""
    start_ray(workers, address)
    try:
        if address:  # an actor that no CPU slot can hold would wait for ever, and its inputs with it
            workers = max(1, min(workers, int(ray.cluster_resources().get("CPU", 1))))
        actors = [RayInputWorker.remote(settings, threads) for _ in range(min(workers, len(jobs)))]
        ray.wait([a.__ray_ready__.remote() for a in actors], num_returns=1)
        events.ready()
        todo = deque(jobs)
        idle = list(actors)
        # ref -> (actor, job, step, next frame index, frame count)
        inflight: dict[Any, tuple[Any, InputJob, str, int, int]] = {}

        def give(actor: Any) -> None:
            if todo:
                job = todo.popleft()
                inflight[actor.open.remote(job)] = (actor, job, "open", 0, 0)
            else:
                idle.append(actor)

        while idle and todo:
            give(idle.pop())
        while inflight:
            ready, _ = ray.wait(list(inflight), num_returns=1)
            actor, job, step, i, n = inflight.pop(ready[0])
            try:
                value = ray.get(ready[0])
            except RayActorError as exc:
                events.finished(result_record(job, "error", actor_error_line(exc)))
                give(RayInputWorker.remote(settings, threads))
                continue
            if isinstance(value, InputResult):
                events.finished(value)  # the input's result (ok after finish, or its error)
                give(actor)
                continue
            if step == "open":
                n = int(value)
                events.opened(job.index, n)
            else:
                events.frame_done(job.index)
                i += 1
            if i < n:
                inflight[actor.frame.remote(i)] = (actor, job, "frame", i, n)
            else:
                inflight[actor.finish.remote()] = (actor, job, "finish", i, n)
        return workers
    finally:
        ray.shutdown()
