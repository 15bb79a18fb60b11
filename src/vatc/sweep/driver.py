"""Run a sweep on Dask: a LocalCluster on this machine, or an existing scheduler.

With no scheduler address, :func:`run_sweep` starts a ``dask.distributed.LocalCluster``
bound to 127.0.0.1, else it submits to the scheduler given (both by :func:`vatc.cluster.connect`,
which ``vatc verify --workers`` uses too).

Points are submitted as they are expanded, at most ``WINDOW_PER_WORKER`` tasks per worker
in flight, so a sweep of 10⁶ points holds only its window in memory; a task runs one point
at first, then as many as take about ``TASK_SECONDS`` (:class:`Batching`), so that short
points are not dominated by the scheduler's cost per task. Each finished point is
handed to the :class:`vatc.sweep.results.ResultStore`, which writes it within
``FLUSH_SECONDS``. A worker that dies takes its running point with it: the scheduler
reschedules that point on another worker (up to ``distributed.scheduler.allowed-failures``
times, then the point is an ``error`` row); a point that raises is retried ``retries``
times. On Ctrl-C the finished points are flushed and the cluster shut down.
"""

from __future__ import annotations

import importlib.util
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vatc.cluster import address as _address
from vatc.cluster import connect, require_workers
from vatc.sweep.definition import SweepSpec
from vatc.sweep.options import STATUSES, result_row
from vatc.sweep.points import draw_table, expand
from vatc.sweep.results import ResultStore
from vatc.sweep.run import run_points

if TYPE_CHECKING:
    from dask.distributed import Client

WINDOW_PER_WORKER = 16
#: points of one task are grouped until a task takes about this long (s): Dask's own cost per
#: task (~10 ms here) then stays small against short points (a paper run takes ~20 ms)
TASK_SECONDS = 0.25
MAX_BATCH = 32


class Batching:
    """How many points go into one task: one while nothing is known, then as many as fill
    :data:`TASK_SECONDS` at the mean wall time seen so far (at most :data:`MAX_BATCH`)."""

    def __init__(self, workers: int) -> None:
        self.workers = max(workers, 1)
        self.size = 1
        self._seconds = 0.0
        self._count = 0

    def observe(self, wall_time: float | None) -> None:
        if wall_time is None:
            return
        self._seconds += float(wall_time)
        self._count += 1
        mean = self._seconds / self._count
        self.size = max(1, min(MAX_BATCH, int(TASK_SECONDS / max(mean, 1e-6))))


@dataclass
class SweepSummary:
    """What one ``run_sweep`` call did."""

    points: int
    skipped: int = 0
    counts: dict = field(default_factory=lambda: dict.fromkeys(STATUSES, 0))
    seconds: float = 0.0
    workers: int = 0
    dashboard: str | None = None
    address: str = ""

    @property
    def ran(self) -> int:
        return sum(self.counts.values())

    @property
    def rate(self) -> float:
        return self.ran / self.seconds if self.seconds > 0 else 0.0


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    dashboard: bool = True,
    retries: int = 1,
    progress: Callable[[SweepSummary, str], None] | None = None,
    client: Client | None = None,
) -> SweepSummary:
    """Run every point of ``spec`` not yet in ``out``; rows written as they finish.

    ``progress(summary, message)`` is called when the cluster is up (message ``"started"``)
    and after each finished point (``"point"``). ``client``: a connected
    ``dask.distributed.Client`` to use (and leave open) instead of ``scheduler``/``workers``,
    for several sweeps on one cluster.
    """
    from dask.distributed import as_completed

    draws = draw_table(spec)
    store = ResultStore(out, spec, draws if spec.draws else ())
    done = store.open(resume=resume)
    summary = SweepSummary(points=spec.size)
    if len(done) >= spec.size and all(p.hash in done for p in expand(spec)):
        summary.skipped = spec.size  # a finished sweep resumed: no cluster to start
        store.start()
        return summary
    own = client is None
    cluster = None
    if client is None:
        client, cluster = connect(scheduler, workers, dashboard)
    assert client is not None  # given, or just connected
    started = time.perf_counter()
    try:
        store.start()
        summary.workers = require_workers(client)
        summary.address = _address(client)
        summary.dashboard = client.dashboard_link if dashboard else None
        if importlib.util.find_spec("bokeh") is None:
            summary.dashboard = None  # without bokeh the scheduler serves no dashboard
        if progress:
            progress(summary, "started")
        window = WINDOW_PER_WORKER * max(summary.workers, 1)
        pending = iter(expand(spec))
        futures: dict = {}
        batch = Batching(summary.workers)

        def submit() -> bool:
            points = []
            for point in pending:
                if point.hash in done:
                    summary.skipped += 1
                    continue
                points.append(point)
                if len(points) >= batch.size:
                    break
            if not points:
                return False
            first = points[0]
            future = client.submit(
                run_points,
                [p.payload() for p in points],
                key=f"vatc-points-{first.index}-{len(points)}-{first.hash[:12]}",
                pure=False,
                retries=retries,
            )
            futures[future.key] = points
            queue.add(future)
            return True

        queue = as_completed([])
        for _ in range(window):
            if not submit():
                break
        for future in queue:
            points = futures.pop(future.key)
            try:
                rows = future.result()
            except Exception as err:  # the worker died too often, or Dask failed it
                reason = f"{type(err).__name__}: {err}"[:300]
                rows = [
                    result_row(
                        point.index,
                        point.hash,
                        point.values,
                        {},
                        status="error",
                        reason=reason,
                        wall_time=None,
                        worker="",
                    )
                    for point in points
                ]
            for row in rows:
                store.add(row)
                summary.counts[row["status"]] = summary.counts.get(row["status"], 0) + 1
                batch.observe(row.get("wall_time"))
            summary.seconds = time.perf_counter() - started
            if progress:
                progress(summary, "point")
            submit()
    finally:
        store.flush()
        summary.seconds = time.perf_counter() - started
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    return summary


def output_folder_default(spec: SweepSpec) -> Path:
    """``sweeps/<name>`` in the working directory."""
    return Path("sweeps") / spec.name
