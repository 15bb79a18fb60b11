"""The branch and bound's boxes on Dask workers (``vatc verify --workers N | --scheduler URL``).

:func:`distributed_boxes` is a block in which every search of :mod:`.branch_bound` hands the
enclosures of each sweep to a :class:`BoxPool`: the children of one sweep are split into one
chunk of columns per worker, each chunk is one task, and the results are put back together
in order. The loop itself (which boxes are kept, bisected, when it stops) stays in this
process and is the serial one, so the certified values are the serial run's: each column's
enclosure depends on that box only.

- **Serial where a search is short.** A search runs here until it has taken
  :data:`SERIAL_SECONDS` of CPU (the search's thread: on a loaded machine its wall time
  says little about its work); only then is its enclosure shipped to the workers (pickled
  with CasADi's pickle context, scattered to every worker once per search). The cluster itself
  (:func:`vatc.cluster.connect`: a LocalCluster on 127.0.0.1, or the scheduler given) is
  started when the first search needs it, so ``--workers`` on a short verification starts
  none. It starts in a thread of its own while the search goes on here (the cluster's start
  and the workers' imports take seconds: about 4 s on a loaded 2-core machine), and the
  search's sweeps go to the workers from the first one after they are ready.
- **Any sweep.** The evaluator calls ``enclose(lo, hi, *args)``: ``args`` go with every task
  (verified PD's target, a float: :func:`.verified_pd.certify_eigenvalue` hands its sweeps
  here too), the results are arrays whose first axis is the columns, put back in order.
- **No box lost.** A chunk stays in this process until its result is back. A worker that
  dies takes its tasks with it; Dask reruns them elsewhere, and a chunk whose task fails
  anyway (the worker died too often, its data was lost) is submitted again (the enclosure
  scattered again if it went with the worker), up to :data:`ATTEMPTS` times, then evaluated
  here. Either way every box of the sweep is evaluated once in the result.
- **Stopping.** Waiting for the tasks is cut into short waits with
  :func:`vatc.interrupts.checkpoint` between them: Ctrl-C and SIGTERM stop the search as
  promptly as the serial one, the tasks are cancelled, the cluster closed.

Dask is imported when a pool first connects: a ``vatc verify`` whose searches are all short
(the paper's arm, planar arms with absolute angles) loads none, whatever ``--workers`` says.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import os
import pickle
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, cast

import numpy as np

from vatc.interrupts import checkpoint, received
from vatc.verification.branch_bound import Enclose, evaluated_by

#: CPU s a search runs here before its boxes go to the workers (shorter searches never do):
#: above :data:`.decrease_certificate.SECONDS`, so ``vatc verify``'s decrease search (3 s of
#: wall time in all) never starts a cluster that takes about 4 s to come up
SERIAL_SECONDS = 4.0
#: a sweep with fewer children is evaluated here (a task's cost would dominate)
MIN_BOXES = 64
#: submissions of one chunk before it is evaluated here instead
ATTEMPTS = 4
WAIT = 0.25  # s between two checkpoints while waiting for tasks (a wait costs ~2 ms of CPU)
#: glibc's allocator in the LocalCluster's workers, read as each process starts. Dask's
#: default sets MALLOC_TRIM_THRESHOLD_=65536 (memory back to the OS at once), which also
#: switches off glibc's rising mmap threshold: every array past 128 KiB is then a fresh
#: mmap whose pages fault in anew, and a verified PD box of the UR5 cost 2.4× its CPU in
#: this process (mostly system time; docs/benchmarks.md). With these, arrays up to 32 MiB
#: come from the heap and up to 64 MiB of freed memory is kept for the next ones.
ALLOCATOR = {"MALLOC_MMAP_THRESHOLD_": str(32 << 20), "MALLOC_TRIM_THRESHOLD_": str(64 << 20)}

#: the enclosures unpickled in this worker process, by token (the last few searches)
_LOADED: OrderedDict[str, Enclose] = OrderedDict()
_LOADED_SIZE = 4
_SPENT = [0.0]  # CPU seconds in enclose_chunk in this process


def dumps(enclose: Enclose) -> bytes:
    """``enclose`` (a bound method or closure over CasADi objects) as bytes."""
    import casadi as ca
    import cloudpickle  # type: ignore[import-untyped]  # dask's dependency

    with ca.global_pickle_context():
        return cloudpickle.dumps(enclose)


def _loaded(token: str, blob: bytes) -> Enclose:
    if token not in _LOADED:
        import casadi as ca

        with ca.global_unpickle_context():
            _LOADED[token] = pickle.loads(blob)
        while len(_LOADED) > _LOADED_SIZE:
            _LOADED.popitem(last=False)
    _LOADED.move_to_end(token)
    return _LOADED[token]


def enclose_chunk(token: str, blob: bytes, lo: np.ndarray, hi: np.ndarray, *args: Any) -> tuple:
    """What a worker runs: the enclosure of the boxes (columns of lo, hi); ``args``: the
    sweep's own arguments (verified PD's target)."""
    start = time.process_time()
    try:
        return _loaded(token, blob)(lo, hi, *args)
    finally:
        _SPENT[0] += time.process_time() - start


def enclose_cpu() -> float:
    """CPU seconds this process spent in :func:`enclose_chunk` (the useful part of a
    worker's CPU: ``client.run(enclose_cpu)``, benchmarks/bench_verify_workers.py)."""
    return _SPENT[0]


def warm() -> None:
    """Run on each worker once connected: the imports an enclosure's unpickling needs, so
    that the first sweep on the workers does not wait for them."""
    import casadi  # noqa: F401

    import vatc.verification.constants  # noqa: F401  # the objectives' and q-box modules


class BoxPool:
    """Dask workers for the boxes of :mod:`.branch_bound` (the module docstring).

    ``workers``: processes of a LocalCluster on 127.0.0.1; ``scheduler``: the address of a
    running scheduler instead. ``progress``: a line when the pool starts and when boxes are
    queued again.
    """

    def __init__(
        self,
        workers: int | None = None,
        scheduler: str | None = None,
        progress: Callable[[str], None] | None = None,
        serial_seconds: float = SERIAL_SECONDS,
    ) -> None:
        self.workers = workers
        self.scheduler = scheduler
        self.progress = progress
        self.serial_seconds = serial_seconds
        self.client: Any = None
        self.cluster: Any = None
        self.size = 0  # workers connected
        self.requeued = 0  # chunks submitted again after a failure
        self.rounds = 0  # sweeps evaluated on the workers
        self.starts = 0  # LocalClusters started (or schedulers connected to) by this pool
        self._starting: Future | None = None  # the start under way in ``_thread``
        self._thread: ThreadPoolExecutor | None = None
        #: called with the futures of each distributed sweep (tests: kill a worker there)
        self.on_submit: Callable[[list], None] | None = None

    def connect(self) -> Any:
        """The client, connecting (or starting the LocalCluster) on first use; waits for a
        start under way (:meth:`ready`) and raises what it raised (bad input: exit 2)."""
        if self.client is None:
            from vatc.cluster import address

            self.client, self.cluster, self.size = self._join() or self._start()
            if self.progress:
                self.progress(
                    f"branch and bound on {self.size} Dask workers ({address(self.client)})"
                )
        return self.client

    def ready(self) -> Any | None:
        """The client once the pool is up, else None: the first call starts it in a thread
        (the search evaluates its sweeps here meanwhile)."""
        if self.client is not None:
            return self.client
        if self._starting is None:
            # a named scheduler is connected to here: quick, and one that does not answer is
            # bad input (exit 2) even when the search would end before a thread said so; the
            # LocalCluster's start and the workers' imports go on in the thread
            early = self._connect_client() if self.scheduler else None
            self._thread = ThreadPoolExecutor(1, thread_name_prefix="vatc-cluster")
            self._starting = self._thread.submit(self._start, early)
        return self.connect() if self._starting.done() else None

    def _connect_client(self) -> tuple[Any, Any]:
        """(client, cluster) of :func:`vatc.cluster.connect` (cluster None for a scheduler),
        a LocalCluster's workers with :data:`ALLOCATOR` in their environment."""
        import dask
        import dask.distributed  # noqa: F401  # its configuration's defaults, read below

        from vatc.cluster import connect

        environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **ALLOCATOR}
        # Dask's nanny takes a variable this process has over its config, and writes its
        # pre-spawn values into this process's environment when it spawns: a cluster started
        # here before (e.g. a sweep's) leaves MALLOC_TRIM_THRESHOLD_=65536 there. So the
        # variables are ours while the workers start, and as they were afterwards.
        before = {k: os.environ.get(k) for k in ALLOCATOR}
        os.environ.update(ALLOCATOR)
        try:
            with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
                return connect(self.scheduler, self.workers, dashboard=False)
        finally:
            for k, v in before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def _start(self, early: tuple[Any, Any] | None = None) -> tuple[Any, Any, int]:
        """(client, cluster, workers): connected (``early``: already), every worker's imports
        done."""
        from vatc.cluster import require_workers

        self.starts += 1
        client, cluster = early or self._connect_client()
        try:
            size = require_workers(client, "--scheduler" if self.scheduler else "--workers")
            client.run(warm)
        except BaseException:
            client.close()
            if cluster is not None:
                cluster.close()
            raise
        return client, cluster, size

    def _join(self) -> tuple[Any, Any, int] | None:
        """What the start under way gave (None if none is): waits for it, raises its error."""
        if self._starting is None:
            return None
        try:
            return self._starting.result()
        finally:
            self._starting = None
            if self._thread is not None:
                self._thread.shutdown(wait=True)
                self._thread = None

    def close(self) -> None:
        """Close the client, and the LocalCluster if this pool started it (also one whose
        start was under way: its failure no longer matters).

        After a signal (:func:`vatc.interrupts.received`) Dask's own logs are silenced while
        it closes: the signal can cut an operation short in this process (a scatter to
        every worker) while the in-process scheduler still runs it, which then fails as the
        workers go and logs a traceback; the run was stopped, that is no error of it."""
        with contextlib.suppress(Exception):
            started = self._join()
            if started is not None:
                self.client, self.cluster, self.size = started
        if received() is None:
            self._close()
            return
        with _silenced():
            self._close()
            gc.collect()  # tasks cut short say "exception never retrieved" when collected

    def _close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    @contextlib.contextmanager
    def session(self, enclose: Enclose, box: Any) -> Iterator[Enclose]:
        """The evaluator of one search (:class:`.branch_bound.Evaluator`)."""
        if self.scheduler and self.client is None and self._starting is None:
            self.ready()  # a named scheduler is contacted at once: unreachable is exit 2
        state = _Session(self, enclose, time.thread_time())
        try:
            yield cast(Enclose, state)  # also called with a sweep's arguments (verified PD)
        finally:
            state.release()


class _Session:
    """One search's evaluation: here at first, on the workers once it has run long enough."""

    def __init__(self, pool: BoxPool, enclose: Enclose, started: float) -> None:
        self.pool = pool
        self.enclose = enclose
        self.started = started
        self.token = ""
        self.blob: bytes = b""
        self.data: Any = None  # the scattered blob
        self.pending: list = []

    def __call__(self, lo: np.ndarray, hi: np.ndarray, *args: Any) -> tuple[np.ndarray, ...]:
        """``enclose(lo, hi, *args)``: here, or one chunk of columns per worker, the results
        (arrays whose first axis is the columns) put back in order."""
        short = time.thread_time() - self.started < self.pool.serial_seconds
        if short or lo.shape[1] < MIN_BOXES:
            return self.enclose(lo, hi, *args)
        client = self.pool.ready()
        if client is None:  # still starting: this sweep here
            return self.enclose(lo, hi, *args)
        if not self.token:
            self.token = uuid.uuid4().hex
            self.blob = dumps(self.enclose)
        chunks = np.array_split(np.arange(lo.shape[1]), max(self.pool.size, 1))
        chunks = [c for c in chunks if c.size]
        parts: list[tuple | None] = [None] * len(chunks)
        attempts = [0] * len(chunks)
        futures = {self._submit(client, lo[:, c], hi[:, c], args): k for k, c in enumerate(chunks)}
        self.pending = list(futures)
        if self.pool.on_submit is not None:
            self.pool.on_submit(list(futures))
        from dask.distributed import wait

        while futures:
            checkpoint()
            try:
                wait(list(futures), timeout=WAIT, return_when="FIRST_COMPLETED")
            except TimeoutError:  # Dask's way of saying none finished yet
                continue
            except Exception:  # some were cancelled (their data died with a worker)
                pass
            done = [f for f in futures if f.status != "pending"]
            for future in done:
                k = futures.pop(future)
                try:
                    parts[k] = future.result()
                    continue
                except Exception:  # the worker died too often, or the data went with it
                    attempts[k] += 1
                c = chunks[k]
                self.pool.requeued += 1
                if self.pool.progress:
                    self.pool.progress(f"a worker was lost: {c.size} boxes queued again")
                if attempts[k] >= ATTEMPTS:
                    parts[k] = self.enclose(lo[:, c], hi[:, c], *args)
                    continue
                futures[self._submit(client, lo[:, c], hi[:, c], args, again=True)] = k
            self.pending = list(futures)
        self.pool.rounds += 1
        done_parts = [p for p in parts if p is not None]
        return tuple(np.concatenate([p[i] for p in done_parts]) for i in range(len(done_parts[0])))

    def _submit(
        self, client: Any, lo: np.ndarray, hi: np.ndarray, args: tuple, *, again: bool = False
    ) -> Any:
        if self.data is None or again:  # again: the copies may have gone with a worker
            self.data = client.scatter(self.blob, broadcast=True, hash=False)
        return client.submit(enclose_chunk, self.token, self.data, lo, hi, *args, pure=False)

    def release(self) -> None:
        """Cancel what is still running (an interrupted search) and drop the scattered data."""
        if self.pool.client is not None:
            with contextlib.suppress(Exception):
                for future in self.pending:
                    future.cancel()
                if self.data is not None:
                    self.data.release()
        self.pending, self.data = [], None


@contextlib.contextmanager
def _silenced() -> Iterator[None]:
    """Dask's loggers and asyncio's (a task's error never retrieved) at CRITICAL."""
    loggers = [logging.getLogger(name) for name in ("distributed", "asyncio")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


@contextlib.contextmanager
def distributed_boxes(
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Iterator[BoxPool]:
    """Every branch and bound in the block spreads its long searches over Dask workers."""
    pool = BoxPool(workers, scheduler, progress)
    try:
        with evaluated_by(pool):
            yield pool
    finally:
        pool.close()


__all__ = ["BoxPool", "distributed_boxes", "enclose_chunk", "enclose_cpu", "warm"]
