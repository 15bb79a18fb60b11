"""The one way vatc reaches a Dask cluster: a LocalCluster on 127.0.0.1, or a scheduler.

Used by the sweeps (:mod:`vatc.sweep.driver`, points) and by ``vatc verify --workers N |
--scheduler URL`` (:mod:`vatc.verification.distributed`, branch-and-bound boxes). Dask is
imported inside the functions only: a command that does not ask for a cluster loads none
of it (start-up stays light).

With no scheduler address, :func:`connect` starts a ``dask.distributed.LocalCluster`` bound
to 127.0.0.1: ``workers`` worker *processes* with one thread each (CasADi, CVODES and the
interval interpreter hold the GIL; processes are what runs in parallel); the scheduler's
HTTP server (the dashboard, if bokeh is installed) listens on 127.0.0.1 at a free port; with
``dashboard=False`` it serves no dashboard pages (Dask's scheduler always serves HTTP, for
its health and metrics routes: left to itself on the fixed port 8787). Every socket the
cluster opens is on 127.0.0.1. With an address (``tcp://host:port``) it connects to that
scheduler and its workers (started with ``dask scheduler`` and ``dask worker``), which must
have vatc installed.
"""

from __future__ import annotations

import logging
import os
from typing import TYPE_CHECKING, Any

from vatc.errors import VatcInputError

if TYPE_CHECKING:
    from dask.distributed import Client

CONNECT_TIMEOUT = "10s"
WORKER_TIMEOUT = 60  # s to wait for a first worker of an existing scheduler


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def connect(scheduler: str | None, workers: int | None, dashboard: bool) -> tuple[Client, Any]:
    """(client, cluster): connected to ``scheduler``, else to a new LocalCluster of
    ``workers`` processes on 127.0.0.1 (``cluster`` None for a scheduler: not ours to close)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT), None
        except OSError as err:  # unreachable, refused, timed out
            raise VatcInputError("--scheduler", "a reachable Dask scheduler", str(err)) from None
    cluster = LocalCluster(
        n_workers=workers or default_workers(),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # the scheduler's HTTP server (the dashboard when bokeh is installed) on a free port;
        # None would not switch it off but put it on the fixed port 8787
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": dashboard},
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def require_workers(client: Client, option: str = "--scheduler") -> int:
    """The number of workers, after waiting up to :data:`WORKER_TIMEOUT` s for a first one
    (a scheduler whose workers are still starting); none by then is bad input of ``option``."""
    if not client.scheduler_info().get("workers"):
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            expected = f"a scheduler with workers (none within {WORKER_TIMEOUT} s)"
            raise VatcInputError(option, expected, address(client)) from None
    return len(client.scheduler_info().get("workers", {}))


def address(client: Client) -> str:
    """The scheduler's address as the client knows it."""
    return str(client.scheduler.address)


__all__ = ["CONNECT_TIMEOUT", "WORKER_TIMEOUT", "address", "connect", "default_workers"]
