"""``--engine local``: a pool of worker processes on this machine, one InputWorker (one Pipeline) each.

Each task is one input (with ``--workers 1`` the one worker runs in the driver's process). Workers report progress (input checked, frame written) through a queue;
the pool runs in ``spawn`` processes so that no thread or ONNX session of the driver is forked.
A worker that dies (killed, out of memory) breaks the pool: its unfinished inputs go to a fresh
pool once more, and an input that breaks a second pool fails with WORKER_DIED.
"""

from __future__ import annotations

import multiprocessing as mp
import queue as queue_mod
import signal
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Iterator

from p2ag.batch.results import BatchEvents, InputResult
from p2ag.batch.worker import InputJob, InputWorker, RunSettings, result_record

WORKER_DIED = "p2ag: error: the worker process died (killed or out of memory) while on this input"

_worker: InputWorker | None = None
_queue: Any = None


def _init(settings: RunSettings, threads: int, progress_queue: Any) -> None:
    global _worker, _queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the driver, which stops the workers
    _worker = InputWorker(settings, threads)
    _worker.prepare()
    _queue = progress_queue
    _queue.put(("ready", -1, 0))


def _run(job: InputJob) -> InputResult:
    assert _worker is not None
    return _worker.run(job, on_open=lambda n: _queue.put(("open", job.index, n)),
                       on_frame=lambda: _queue.put(("frame", job.index, 1)))


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_local(jobs: list[InputJob], settings: RunSettings, workers: int, threads: int, events: BatchEvents) -> None:
    """Run ``jobs`` on ``workers`` processes, telling ``events`` (ready, opened, frame_done, finished) as they go.

    One worker runs in this process: a pool of one would only add its start-up (about 2 s)."""
    if workers == 1:
        worker = InputWorker(settings, threads)
        worker.prepare()
        events.ready()
        for job in jobs:
            events.finished(worker.run(job, on_open=lambda n, i=job.index: events.opened(i, n),
                                       on_frame=lambda i=job.index: events.frame_done(i)))
        return
    ctx = mp.get_context("spawn")
    progress_queue = ctx.Queue()
    tries: dict[int, int] = {}

    def drain() -> None:
        while True:
            try:
                kind, index, n = progress_queue.get_nowait()
            except queue_mod.Empty:
                return
            if kind == "ready":
                events.ready()
            elif kind == "open":
                events.opened(index, n)
            else:
                events.frame_done(index)

    pending = list(jobs)
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx, initializer=_init,
                                   initargs=(settings, threads, progress_queue))
        try:
            with _sigint_ignored():  # the workers start (in submit) ignoring Ctrl-C, from their first import on
                futures = {pool.submit(_run, job): job for job in pending}
            pending = []
            not_done = set(futures)
            while not_done:
                done, not_done = wait(not_done, timeout=0.1, return_when=FIRST_COMPLETED)
                drain()
                for fut in done:
                    job = futures[fut]
                    try:
                        events.finished(fut.result())
                    except BrokenProcessPool:  # every unfinished input of the pool: try it once more
                        tries[job.index] = tries.get(job.index, 0) + 1
                        if tries[job.index] > 1:
                            events.finished(result_record(job, "error", WORKER_DIED))
                        else:
                            pending.append(job)
            drain()
        except BaseException:  # Ctrl-C: stop the workers now; what they wrote is whole (atomic writes)
            procs = list((getattr(pool, "_processes", None) or {}).values())
            for proc in procs:
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
