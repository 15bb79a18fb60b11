"""Run a sweep on Dask: a LocalCluster on this machine, or an existing scheduler.

With no scheduler address, :func:`run_sweep` starts a ``dask.distributed.LocalCluster``
bound to 127.0.0.1: ``workers`` worker *processes* with one thread each (CasADi and CVODES
hold the GIL; processes are what runs points in parallel); the scheduler's HTTP server
(the dashboard, if bokeh is installed) listens on 127.0.0.1 at a free port, or not at all
with ``dashboard=False``. Every socket the cluster opens is on 127.0.0.1. With an address
(``tcp://host:port``) it submits to that scheduler and its workers (started with
``dask scheduler`` and ``dask worker``), which must have vatc installed.

Points are submitted as they are expanded, at most ``WINDOW_PER_WORKER`` per worker in
flight, so a sweep of 10⁶ points holds only its window in memory. Each finished point is
handed to the :class:`vatc.sweep.results.ResultStore`, which writes it within
``FLUSH_SECONDS``. A worker that dies takes its running point with it: the scheduler
reschedules that point on another worker (up to ``distributed.scheduler.allowed-failures``
times, then the point is an ``error`` row); a point that raises is retried ``retries``
times. On Ctrl-C the finished points are flushed and the cluster shut down.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vatc.errors import VatcInputError
from vatc.sweep.points import draw_table, expand
from vatc.sweep.results import ResultStore
from vatc.sweep.run import run_point
from vatc.sweep.spec import SweepSpec

if TYPE_CHECKING:
    from dask.distributed import Client

WINDOW_PER_WORKER = 16
CONNECT_TIMEOUT = "10s"
WORKER_TIMEOUT = 60  # s to wait for a first worker of an existing scheduler


@dataclass
class SweepSummary:
    """What one ``run_sweep`` call did."""

    points: int
    skipped: int = 0
    counts: dict = field(default_factory=lambda: {"ok": 0, "diverged": 0, "error": 0})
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


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _client(scheduler: str | None, workers: int | None, dashboard: bool):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout=CONNECT_TIMEOUT), None
    cluster = LocalCluster(
        n_workers=workers or default_workers(),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # the scheduler's HTTP server (the dashboard when bokeh is installed) on a free port
        dashboard_address="127.0.0.1:0" if dashboard else None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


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
        client, cluster = _client(scheduler, workers, dashboard)
    assert client is not None  # given, or just connected
    started = time.perf_counter()
    try:
        store.start()
        if not client.scheduler_info().get("workers"):
            try:  # a scheduler whose workers are still starting, or that has none
                client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except TimeoutError:
                raise VatcInputError(
                    "--scheduler",
                    f"a scheduler with workers (none within {WORKER_TIMEOUT} s)",
                    _address(client),
                ) from None
        info = client.scheduler_info()
        summary.workers = len(info.get("workers", {}))
        summary.address = _address(client)
        summary.dashboard = client.dashboard_link if dashboard else None
        if importlib.util.find_spec("bokeh") is None:
            summary.dashboard = None  # without bokeh the scheduler serves no dashboard
        if progress:
            progress(summary, "started")
        window = WINDOW_PER_WORKER * max(summary.workers, 1)
        pending = iter(expand(spec))
        futures = {}

        def submit() -> bool:
            for point in pending:
                if point.hash in done:
                    summary.skipped += 1
                    continue
                future = client.submit(
                    run_point,
                    point.payload(),
                    key=f"vatc-point-{point.index}-{point.hash[:12]}",
                    pure=False,
                    retries=retries,
                )
                futures[future.key] = point
                queue.add(future)
                return True
            return False

        queue = as_completed([])
        for _ in range(window):
            if not submit():
                break
        for future in queue:
            point = futures.pop(future.key)
            try:
                row = future.result()
            except Exception as err:  # the worker died too often, or Dask failed it
                row = {
                    "point": point.index,
                    "hash": point.hash,
                    **point.values,
                    "status": "error",
                    "reason": f"{type(err).__name__}: {err}"[:300],
                    "wall_time": None,
                    "worker": "",
                }
            store.add(row)
            summary.counts[row["status"]] = summary.counts.get(row["status"], 0) + 1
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


def _address(client: Client) -> str:
    """The scheduler's address as the client knows it."""
    return str(client.scheduler.address)


def output_folder_default(spec: SweepSpec) -> Path:
    """``sweeps/<name>`` in the working directory."""
    return Path("sweeps") / spec.name
