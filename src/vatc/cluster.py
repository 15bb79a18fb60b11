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

Three things make the workers of a LocalCluster use the cores they are given:

- **One BLAS thread each.** ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
  ``MKL_NUM_THREADS`` are 1 in every worker (:data:`SINGLE_THREADED`, set before the process
  starts, whatever the Dask configuration says): N workers with a BLAS pool each would
  oversubscribe N cores.
- **A session each.** Linux's autogroup scheduler
  (``/proc/sys/kernel/sched_autogroup_enabled``, on by default on desktop kernels) shares
  the CPU between *sessions*, not processes: two workers
  in the session of the ``vatc`` that started them get, on a busy machine, the CPU time of
  one process (measured: two busy processes took 6.5 s each for 3 s of CPU, against 3.3 s
  for one alone and 4.5 s each in sessions of their own; docs/benchmarks.md). Each worker
  therefore starts a session of its own (:func:`dask_setup`, the workers' preload), as a
  ``dask worker`` started in its own terminal would be. It stays the child of its nanny (in
  the ``vatc`` process): the cluster still stops with it.
- **Quiet when idle.** Dask's own periodic work (:data:`QUIET`: the event loops' 20 ms tick,
  the system and memory monitors, the workers' statistical profiler sampling every 10 ms)
  cost, on this 2-core machine, 0.045 of a core in the client and scheduler and 0.055 in
  two idle workers; with :data:`QUIET` 0.016 and 0.010. The profiler feeds only the
  dashboard's profile page, so it stays on when a dashboard is asked for (``vatc sweep
  --dashboard``).
"""

from __future__ import annotations

import logging
import os
from typing import TYPE_CHECKING, Any

from vatc.errors import VatcInputError

if TYPE_CHECKING:
    from dask.distributed import Client

CONNECT_TIMEOUT = "10s"
#: the environment of every LocalCluster worker, before it starts (one BLAS thread each)
SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
WORKER_TIMEOUT = 60  # s to wait for a first worker of an existing scheduler
#: Dask's periodic work made rarer in the client, the scheduler and the workers (the module
#: docstring); the tick only times how long the event loop was blocked, for a warning
QUIET = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "500ms",
}
#: the workers' statistical profiler (the dashboard's profile page) off
NO_PROFILE = {"distributed.worker.profile.enabled": False}


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def connect(scheduler: str | None, workers: int | None, dashboard: bool) -> tuple[Client, Any]:
    """(client, cluster): connected to ``scheduler``, else to a new LocalCluster of
    ``workers`` processes on 127.0.0.1 (``cluster`` None for a scheduler: not ours to close)."""
    import dask
    from dask.distributed import Client

    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **SINGLE_THREADED}
    quiet = QUIET if dashboard else {**QUIET, **NO_PROFILE}
    # read as the client, the scheduler and the nannies are made (a worker gets its nanny's)
    with dask.config.set({**quiet, "distributed.nanny.pre-spawn-environ": environ}):
        if scheduler:
            try:
                return Client(scheduler, timeout=CONNECT_TIMEOUT), None
            except OSError as err:  # unreachable, refused, timed out
                expected = "a reachable Dask scheduler"
                raise VatcInputError("--scheduler", expected, str(err)) from None
        cluster = _local_cluster(workers or default_workers(), dashboard)
        return Client(cluster), cluster


def _local_cluster(workers: int, dashboard: bool) -> Any:
    """``workers`` processes of one thread on 127.0.0.1 (the module docstring)."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # the scheduler's HTTP server (the dashboard when bokeh is installed) on a free port;
        # None would not switch it off but put it on the fixed port 8787
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": dashboard},
        silence_logs=logging.ERROR,
        preload=[__name__],  # dask_setup below, in each worker process
    )


def dask_setup(worker: Any) -> None:
    """The workers' preload (Dask calls it in each worker process of a LocalCluster as it
    starts): a session of its own, so that the autogroup scheduler gives it a process's share
    of the CPU (the module docstring), and no tracebacks of its own on vatc's stderr.

    A worker logs "Failed to communicate with scheduler during heartbeat" with a traceback
    when the scheduler closes under a heartbeat, which a Ctrl-C during a search can make it
    do (vatc closes the cluster as it unwinds); that is no error of the run. A task's own
    error reaches vatc through its future, so the worker's log adds nothing there either.
    """
    own_session()
    logging.getLogger("distributed.worker").setLevel(logging.CRITICAL)


def own_session() -> None:
    """Make this process a session leader (no-op where it already leads one, or off Linux)."""
    try:
        if os.getsid(0) != os.getpid():
            os.setsid()
    except (AttributeError, OSError):  # pragma: no cover - not POSIX, or a group leader
        pass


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


__all__ = [
    "CONNECT_TIMEOUT",
    "NO_PROFILE",
    "QUIET",
    "SINGLE_THREADED",
    "WORKER_TIMEOUT",
    "address",
    "connect",
    "dask_setup",
    "default_workers",
]
