"""Run a campaign's tasks on Dask distributed (or serially in-process) into its directory.

- Cluster: ``scheduler`` "tcp://HOST:8786" joins an existing cluster (workers need only the
  package installed); otherwise a ``LocalCluster`` of ``workers`` processes (default: the CPUs
  this process may use), one thread each (the planners hold the GIL and SCIP/OMPL are
  single-threaded). ``workers=0`` runs the tasks serially in this process without Dask: the
  reference the distributed runs must equal.
- Scheduling: the LocalCluster's scheduler sends every task to the workers at once
  (``distributed.scheduler.worker-saturation`` = inf, ``local_cluster``): campaign tasks are
  independent, so Dask's root-task queuing only adds a scheduler round trip per task (measured
  here: 4.2 -> 2.1 ms per trivial task); work stealing still balances the workers and a dead
  worker's tasks are re-run elsewhere. An existing scheduler keeps its own configuration
  (``DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=inf`` where it is started does the same).
- Tasks: submitted with their ``Task.key`` as the Dask key (content-addressed: two clients
  submitting the same task share one computation; the key is not random as ``pure=False``
  would make it), ``retries=RETRIES`` for a task whose worker raised; a worker that dies is
  the scheduler's business (its tasks are re-run elsewhere, ``distributed.scheduler.
  allowed-failures``). The runner never raises, so a task either gives its row or, if its
  workers keep dying, stays missing (counted, and run again by the next run).
- Results: gathered as they complete (``as_completed``), written in batches (every
  ``BATCH_ROWS`` rows or ``BATCH_S`` seconds) by ``results.write_batch``; keys already in the
  directory are skipped, so a re-run of a killed campaign runs only what is missing and a
  finished campaign runs nothing.
- Progress on stderr: done/total, rate and ETA, one line (rewritten in place on a terminal).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from ecoswarm.campaign.results import done_keys, open_directory, write_batch
from ecoswarm.campaign.runners import run_task
from ecoswarm.campaign.spec import CampaignSpec, expand
from ecoswarm.campaign.task import Task

RETRIES = 2
BATCH_ROWS = 25
BATCH_S = 2.0
Runner = Callable[[Task], dict[str, Any]]


@dataclass(frozen=True, slots=True)
class CampaignRun:
    directory: Path
    total: int  # tasks in the spec
    skipped: int  # already in the directory
    ran: int  # rows written by this run
    missing: int  # tasks that gave no row (workers kept dying); a re-run retries them
    failed: int  # rows written with status != ok
    wall_s: float


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        (os.cpu_count() or 1)


class Progress:
    """done/total, tasks/min and ETA on ``stream``; in place on a terminal, else a line per
    ``every_s`` seconds."""

    def __init__(self, total: int, stream: TextIO | None = sys.stderr, every_s: float = 5.0):
        self.total, self.stream, self.every_s = total, stream, every_s
        self.done, self.t0, self.last = 0, time.monotonic(), 0.0
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def step(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if self.done == self.total or now - self.last >= (0.2 if self.tty else self.every_s):
            self.last = now
            self._write(now)

    def _write(self, now: float) -> None:
        if self.stream is None:
            return
        elapsed = now - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:.0f} s" if rate > 0 else "?"
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total}  "
                f"{rate * 60:.1f} tasks/min  elapsed {elapsed:.0f} s  ETA {eta}")
        end = "\n" if not self.tty or self.done == self.total else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


class _Writer:
    def __init__(self, directory: Path) -> None:
        self.directory, self.rows, self.t = directory, [], time.monotonic()
        self.written = self.failed = 0

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if len(self.rows) >= BATCH_ROWS or time.monotonic() - self.t >= BATCH_S:
            self.flush()

    def flush(self) -> None:
        write_batch(self.directory, self.rows)
        self.written += len(self.rows)
        self.failed += sum(r["status"] != "ok" for r in self.rows)
        self.rows, self.t = [], time.monotonic()


def results_directory(spec: CampaignSpec, results_root: Path) -> Path:
    return results_root / spec.directory_name


def run_campaign(spec: CampaignSpec, results_root: Path, *, scheduler: str | None = None,
                 workers: int | None = None, runner: Runner = run_task,
                 progress: TextIO | None = sys.stderr) -> CampaignRun:
    """Run what is missing of ``spec`` into ``results_root/<name>-<hash>``."""
    t0 = time.monotonic()
    directory = open_directory(results_directory(spec, results_root),
                               spec.model_dump(mode="json"))
    tasks = expand(spec)
    done = done_keys(directory)
    todo = [t for t in tasks if t.key not in done]
    writer = _Writer(directory)
    bar = Progress(len(todo), progress)
    missing = 0
    try:
        if not todo:
            pass
        elif workers == 0 and scheduler is None:
            for t in todo:
                writer.add(runner(t))
                bar.step()
        else:
            missing = _run_dask(todo, runner, writer, bar, scheduler, workers)
    finally:
        writer.flush()
    return CampaignRun(directory, len(tasks), len(tasks) - len(todo), writer.written, missing,
                       writer.failed, time.monotonic() - t0)


def local_cluster(workers: int):
    """A LocalCluster of ``workers`` one-thread processes that sends tasks without queuing."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.worker-saturation": float("inf")}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=":0", silence_logs=logging.ERROR)


def _run_dask(todo: list[Task], runner: Runner, writer: _Writer, bar: Progress,
              scheduler: str | None, workers: int | None) -> int:
    from distributed import Client, as_completed

    cluster = None
    if scheduler is None:
        cluster = local_cluster(workers or default_workers())
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout="30s")
    missing = 0
    try:
        futures = client.map(runner, todo, key=[f"campaign-{t.key}" for t in todo],
                             retries=RETRIES)  # one graph update, not one per task
        for batch in as_completed(futures).batches():  # each future once, gathered together
            done = [f for f in batch if f.status == "finished"]
            for f in batch:
                if f.status != "finished":  # KilledWorker & co: missing, retried by a re-run
                    logging.getLogger(__name__).warning("task %s gave no row (%s)", f.key,
                                                        f.status)
                    missing += 1
            for row in client.gather(done):
                writer.add(row)
            for f in batch:
                f.release()
            bar.step(len(batch))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return missing
