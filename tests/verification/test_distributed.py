"""The branch and bound's boxes on Dask workers (vatc.verification.distributed): the serial
values (the q-box and exact searches, verified PD), no box lost when a worker dies
mid-search, serial where a search is short (no cluster for the paper arm and the planar
absolute-angle arms), ``--workers`` defaulting to the usable cores, and the live progress
line."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import types

import cloudpickle
import numpy as np
import pytest

from vatc.model import model_of
from vatc.scenarios import load_scenario
from vatc.verification import verified_pd as vp
from vatc.verification.branch_bound import evaluated_by, maximize, progress_line
from vatc.verification.constants import mass_polynomial, matrix_objectives, objectives
from vatc.verification.distributed import SERIAL_SECONDS, BoxPool, distributed_boxes
from vatc.verification.matrix_bounds import maximize_matrix
from vatc.verification.tensor_norm import norm_bound, rounding_margin

pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def arm():
    """Three rods with relative angles: exact searches of thousands of boxes per sweep."""
    return model_of(load_scenario("study-3link", ["model.angles=relative"]).model)


@pytest.fixture(scope="module")
def rods():
    """Four rods with relative angles: λm's q-box search, 1024 boxes per sweep."""
    return model_of(load_scenario("study-4link", ["model.angles=relative"]).model)


@pytest.fixture(scope="module")
def pool():
    """Two worker processes; every search distributed from its first sweep."""
    boxes = BoxPool(workers=2, serial_seconds=0.0)
    boxes.connect()
    yield boxes
    boxes.close()


def _same(a, b) -> None:
    assert (a.upper, a.attained, a.boxes, a.converged) == (
        b.upper,
        b.attained,
        b.boxes,
        b.converged,
    )
    assert np.array_equal(a.argmax, b.argmax)


def test_the_workers_give_the_serial_values(arm, rods, pool):
    matrix = matrix_objectives(rods)["lambda_m"]
    exact = objectives(arm)["c1"]
    serial_m = maximize_matrix(matrix, rtol=1e-2, budget=6_000)
    serial_e = maximize(exact, rtol=1e-2, budget=60_000)
    rounds = pool.rounds
    with evaluated_by(pool):
        _same(maximize_matrix(matrix, rtol=1e-2, budget=6_000), serial_m)
        _same(maximize(exact, rtol=1e-2, budget=60_000), serial_e)
    assert pool.rounds > rounds + 2  # the sweeps did go to the workers
    assert serial_m.boxes > 1000 and serial_e.boxes > 1000


class _DiesOnce:
    """An enclosure whose worker process kills itself (SIGKILL) on its first call in it,
    mid-task, the first time only (a marker file says it happened); never in the test's own
    process (which evaluates the first, small sweeps itself)."""

    def __init__(self, enclose, marker: str) -> None:
        self.enclose, self.marker, self.home = enclose, marker, os.getpid()

    def __call__(self, lo, hi):
        if os.getpid() != self.home and not os.path.exists(self.marker):
            with open(self.marker, "w") as f:
                f.write(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return self.enclose(lo, hi)


def test_a_worker_killed_mid_task_loses_no_box(rods, pool, tmp_path):
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import it
    matrix = matrix_objectives(rods)["lambda_m"]
    serial = maximize_matrix(matrix, rtol=1e-2, budget=4_000)
    from vatc.verification.matrix_bounds import _Enclosure

    marker = tmp_path / "killed"
    dying = _DiesOnce(_Enclosure(matrix), str(marker))
    boxes = types.SimpleNamespace(
        name=matrix.name, lower=matrix.lower, upper=matrix.upper, active=matrix.active
    )
    from vatc.verification.branch_bound import search

    def enclose(lo, hi):
        upper, pointwise, reached, split = dying(lo, hi)
        return upper, reached, pointwise, split

    with evaluated_by(pool):
        found = search(enclose, boxes, rtol=1e-2, batch=512, budget=4_000)
    assert marker.exists() and int(marker.read_text()) != os.getpid()  # a worker died
    assert (found.upper, found.boxes, found.converged) == (
        serial.upper,
        serial.boxes,
        serial.converged,
    )


def test_a_worker_killed_from_outside_mid_search(rods, pool):
    """SIGKILL to a worker process right after a sweep's chunks were submitted."""
    matrix = matrix_objectives(rods)["lambda_m"]
    serial = maximize_matrix(matrix, rtol=1e-2, budget=6_000)
    found = _with_a_worker_killed(pool, 3, lambda: maximize_matrix(matrix, rtol=1e-2, budget=6_000))
    _same(found, serial)


def _with_a_worker_killed(pool, submission: int, run):
    """run() on the pool, one worker SIGKILLed right after the ``submission``-th sweep's
    chunks went out; the search must have gone on past it and that process be gone."""
    client = pool.connect()
    pids = list(client.run(os.getpid).values())
    calls = []

    def kill_one(futures) -> None:
        calls.append(len(futures))
        if len(calls) == submission:
            os.kill(pids[0], signal.SIGKILL)

    pool.on_submit = kill_one
    try:
        with evaluated_by(pool):
            found = run()
    finally:
        pool.on_submit = None
    assert len(calls) > submission
    assert pids[0] not in client.run(os.getpid).values()  # that process is gone
    return found


def test_the_pool_starts_while_the_search_goes_on(rods):
    """The first search that wants workers starts the cluster in a thread and evaluates its
    sweeps here until the workers are up; then they go to the workers, same values."""
    matrix = matrix_objectives(rods)["lambda_m"]
    serial = maximize_matrix(matrix, rtol=1e-2, budget=6_000)
    boxes = BoxPool(workers=2, serial_seconds=0.0)
    up: list[bool] = []
    ready = boxes.ready

    def spy():
        client = ready()
        up.append(client is not None)
        return client

    boxes.ready = spy
    try:
        with evaluated_by(boxes):
            for _ in range(20):  # until a search had sweeps on the workers
                _same(maximize_matrix(matrix, rtol=1e-2, budget=6_000), serial)
                if boxes.rounds:
                    break
    finally:
        boxes.close()
    assert up[0] is False  # the first sweep that wanted workers: here, the start under way
    assert up[-1] is True and boxes.rounds > 0
    assert boxes.client is None and boxes.size == 2


@pytest.fixture(scope="module")
def ur5_mass():
    """The UR5's M as a trig polynomial (verified PD): 0.5 ms of CPU a box."""
    return mass_polynomial(model_of(load_scenario("ur5").model))


@pytest.fixture(scope="module")
def rods_mass(rods):
    """Four rods with relative angles (sin/cos of sums of angles): λm converges at 2 %."""
    return mass_polynomial(rods)


def _same_pd(a: vp.EigenvalueResult, b: vp.EigenvalueResult) -> None:
    assert (a.certified, a.attained, a.boxes, a.converged, a.stages) == (
        b.certified,
        b.attained,
        b.boxes,
        b.converged,
        b.stages,
    )
    assert np.array_equal(a.argmax, b.argmax)


def _seed_at_zero(trig, sign):
    """A genuine but poor seed of verified PD: σλ at q = 0, rounded up as ``_seed`` rounds.
    The UR5's λM is 4.603 there and 4.735 at the seed's point: the best centre value, and
    with it the target, moves during the search."""
    a0 = trig.at(np.zeros((trig.d, 1)))
    w = np.linalg.eigvalsh(a0)[0]
    value = sign * (w[0] if sign > 0 else w[-1])
    value += rounding_margin(a0)[0] + norm_bound(trig.round_matrix[None])[0]
    return float(value), np.zeros(trig.n)


def test_verified_pd_depends_on_its_sweeps_not_on_its_stacks(ur5_mass, monkeypatch):
    """A sweep has one target and each box's verdict depends on that box and the target
    only: stacks of 7 or 32 boxes inside the sweeps give the same result, box for box. Where
    the target moves (a poor seed), sweeps of 64 boxes give another result than sweeps of
    256: so the loop, not the evaluator, must fix them (it does: the same everywhere)."""
    monkeypatch.setattr(vp, "_seed", _seed_at_zero)
    seed = -_seed_at_zero(ur5_mass, -1.0)[0]

    def run(sweep: int, batch: int) -> vp.EigenvalueResult:
        return vp.certify_eigenvalue(
            ur5_mass, "upper", rtol=0.02, budget=3_000, sweep=sweep, batch=batch
        )

    wide = run(256, 32)
    _same_pd(run(256, 7), wide)
    assert wide.attained > seed * 1.01  # the target moved during the search
    narrow = run(64, 32)
    assert narrow.attained != wide.attained and narrow.stages != wide.stages


def test_verified_pd_on_the_workers_gives_the_serial_values(ur5_mass, rods_mass, pool, monkeypatch):
    """λm, λM of the UR5 (at a budget; λM from a poor seed, so that its target moves) and
    of four relative-angle rods (converged), serial and with every sweep on the two
    workers: equal as floats, box for box."""
    runs = [
        (ur5_mass, "lower", {"budget": 4_000}, vp._seed),
        (ur5_mass, "upper", {"budget": 3_000, "sweep": 256}, _seed_at_zero),
        (rods_mass, "lower", {"budget": 10**6, "sweep": 64}, vp._seed),
        (rods_mass, "upper", {"budget": 10**6, "sweep": 64}, vp._seed),
    ]
    for trig, side, options, seed in runs:
        monkeypatch.setattr(vp, "_seed", seed)
        serial = vp.certify_eigenvalue(trig, side, rtol=0.02, **options)
        rounds = pool.rounds
        with evaluated_by(pool):
            spread = vp.certify_eigenvalue(trig, side, rtol=0.02, **options)
        _same_pd(spread, serial)
        assert pool.rounds > rounds, (side, options)  # sweeps went to the workers
        assert serial.boxes > 100 and serial.converged == (trig is rods_mass)


def test_verified_pd_loses_no_box_when_a_worker_is_killed(ur5_mass, pool):
    """SIGKILL to a worker process right after a verified PD sweep was submitted."""
    serial = vp.certify_eigenvalue(ur5_mass, "lower", rtol=0.02, budget=4_000)
    found = _with_a_worker_killed(
        pool, 2, lambda: vp.certify_eigenvalue(ur5_mass, "lower", rtol=0.02, budget=4_000)
    )
    _same_pd(found, serial)


@pytest.mark.parametrize(
    ("scenario", "extra"),
    [("paper", []), ("study-3link", []), ("study-4link", [])],
)
def test_short_verifications_start_no_cluster(scenario, extra):
    """Every search of the paper arm (exact) and of the planar absolute-angle arms (closed
    forms, αM's z-search), and the decrease certificate's (3 s of wall time at most: below
    the serial CPU seconds by construction), ends within the serial CPU seconds: the pool
    never starts a cluster."""
    from vatc.verification import verify_scenario
    from vatc.verification.decrease_certificate import SECONDS

    assert SERIAL_SECONDS > SECONDS
    sc = load_scenario(scenario, extra)
    with distributed_boxes(workers=2) as boxes:
        found = verify_scenario(sc, samples=100, run=False, use_cache=False)
    assert found.constants.lambda_m.boxes >= 0 and boxes.starts == 0 and boxes.client is None


def test_workers_default_to_the_usable_cores(monkeypatch):
    from vatc.cli.verify import verify_workers

    for cores, expected in (({0}, None), ({0, 1}, 2), ({0, 2, 5}, 3)):
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid, c=cores: c)
        assert verify_workers(None, None) == expected  # one usable core: serial, no pool
    assert verify_workers(1, None) is None  # --workers 1: serial
    assert verify_workers(4, None) == 4
    assert verify_workers(None, "tcp://127.0.0.1:8786") is None  # the scheduler's workers


def test_verify_uses_the_default_pool_and_says_so(monkeypatch):
    """Without --workers, vatc verify opens a pool of the usable cores (which starts no
    cluster for the paper arm); --workers 1 opens none; --help names the default."""
    from click.testing import CliRunner

    from vatc.cli import main
    from vatc.cluster import default_workers
    from vatc.verification import distributed

    opened: list = []
    pool = distributed.distributed_boxes

    def record(workers, scheduler, progress=None):
        opened.append((workers, scheduler))
        return pool(workers, scheduler, progress)

    monkeypatch.setattr(distributed, "distributed_boxes", record)
    argv = ["verify", "--no-run", "--samples", "100", "-q", "--no-cache"]
    for extra in ([], ["--workers", "1"]):
        res = CliRunner().invoke(main, argv + extra)
        assert res.exit_code == 1, res.output  # the paper's gains fail (16): a verdict
    cores = default_workers()
    assert opened == ([(cores, None)] if cores > 1 else [])
    text = " ".join(CliRunner().invoke(main, ["verify", "--help"]).stdout.split())
    assert f"[default: the usable cores, {cores} here]" in text


def _worker_setup() -> tuple:
    return (
        os.getsid(0) == os.getpid(),
        os.getppid(),
        [os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")],
    )


def test_local_workers_run_in_sessions_of_their_own_with_one_blas_thread(pool):
    """vatc.cluster: each worker leads its own session (the autogroup scheduler gives it a
    process's share of the CPU) and stays this process's child; one BLAS thread each."""
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    info = pool.connect().run(_worker_setup)
    assert len(info) == 2
    for leader, parent, threads in info.values():
        assert leader and parent == os.getpid()
        assert threads == ["1", "1", "1"]


def _allocator() -> dict:
    return {k: os.environ.get(k) for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")}


def test_local_workers_keep_freed_memory(monkeypatch):
    """Not Dask's MALLOC_TRIM_THRESHOLD_=65536 (a fresh mmap for every large array: a
    verified PD box cost 2.2× its CPU here): 32 MiB from the heap, 64 MiB kept; also where a
    cluster started earlier in this process left Dask's value in its environment (the nanny
    prefers it to its config: seen when the whole suite ran), which is restored after."""
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    boxes = BoxPool(workers=2, serial_seconds=0.0)
    try:
        found = list(boxes.connect().run(_allocator).values())
    finally:
        boxes.close()
    kept = {"MALLOC_MMAP_THRESHOLD_": "33554432", "MALLOC_TRIM_THRESHOLD_": "67108864"}
    assert found == [kept, kept]
    assert _allocator() == {"MALLOC_MMAP_THRESHOLD_": None, "MALLOC_TRIM_THRESHOLD_": "65536"}


def test_short_searches_stay_serial(arm):
    boxes = BoxPool(workers=2)  # the default: serial for the first seconds of a search
    with evaluated_by(boxes):
        found = maximize(objectives(arm)["lambda_M"], rtol=1e-2, budget=5_000)
    assert found.boxes > 0 and boxes.client is None and boxes.rounds == 0  # no cluster


def test_verify_loads_dask_only_when_a_cluster_starts(tmp_path):
    """The paper arm with the default --workers (the usable cores): its searches are short,
    no cluster starts, dask is never imported (the constants recomputed: --no-cache)."""
    code = (
        "import sys\nfrom vatc.cli import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        "print('DASK', 'distributed' in sys.modules)\n"
    )
    base = [sys.executable, "-c", code, "verify", "--no-run", "--samples", "100", "-q"]
    base.append("--no-cache")
    plain = subprocess.run(base, capture_output=True, text=True)
    assert "DASK False" in plain.stdout, plain.stderr[-500:]
    both = subprocess.run(
        [*base, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
        capture_output=True,
        text=True,
    )
    assert both.stderr.strip().splitlines() == [
        "vatc: error: --workers: expected no --workers with --scheduler (its workers run), got 2"
    ]


def test_an_unreachable_scheduler_is_one_line_exit_2():
    proc = subprocess.run(
        # four rods with relative angles: λm's search runs long enough to want workers
        [sys.executable, "-m", "vatc", "verify", "study-4link", "--no-run", "--samples", "100"]
        + ["-q", "--scheduler", "tcp://127.0.0.1:9", "--set", "model.angles=relative"],
        capture_output=True,
        text=True,
        env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"},
        timeout=300,
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr[-1000:]
    assert lines[0].startswith("vatc: error: --scheduler: expected a reachable Dask scheduler")


def test_the_progress_line_speaks_the_constants_form(arm):
    lm = objectives(arm)["lambda_m"]  # maximises −vᵀMv: its bound −0.2 is λm ≥ 0.2
    line = progress_line(lm, 100, 7, -0.2, -0.25)
    assert line == "λm{M}: 100 boxes, 7 alive, bound 0.2, attained 0.25, gap 20 %"
    c1 = objectives(arm)["c1"]  # a squared norm: the line shows the norm
    assert progress_line(c1, 5, 1, 4.0, 2.25).endswith("bound 2, attained 1.5, gap 33.3 %")
    q_box = matrix_objectives(arm)["c1"]  # the q-box method works on the norm itself
    assert "bound 4, attained 2.25" in progress_line(q_box, 5, 1, 4.0, 2.25)
    lines: list[str] = []
    maximize(objectives(arm)["c_g"], rtol=1e-3, budget=20_000, progress=lines.append)
    assert lines and all(" boxes, " in x and "gap" in x for x in lines)
    assert lines[-1].startswith("cg: ")


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130)])
def test_a_signal_stops_a_distributed_search(tmp_path, sig, code):
    """Ctrl-C while the boxes are on the workers: exit 130 promptly, no report, no Traceback."""
    from processes import signal_when_ready

    report = tmp_path / "r.md"
    run = signal_when_ready(
        ["verify", str(_six_rods(tmp_path)), "--set", "model.angles=relative", "--budget", "3000"]
        + ["--workers", "2", "--no-cache", "--progress", "--report", str(report)],
        _on_the_workers,
        sig,
        ready_within=240,
        exit_within=60,
    )
    assert run.code == code, run.stderr[-2000:]
    assert run.waited < 15.0, run.waited  # the cluster's shutdown included
    assert not report.exists() and "Traceback" not in run.stderr


def _six_rods(tmp_path):
    """study-4link with two more rods: with relative angles its trig q-box searches of c1, c2
    and cg run far past 3 000 boxes (the 4-link arm's all end before a pool is up)."""
    from vatc.scenarios.files import scenario_text

    text = scenario_text("study-4link")[1]
    last = '    { m = 1.0, l = 0.3, shape = "uniform_rod" },\n'
    more = "".join(
        f'    {{ m = {m}, l = {length}, shape = "uniform_rod" }},\n'
        for m, length in ((0.8, 0.3), (0.5, 0.2))
    )
    assert last in text
    text = text.replace(last, last + more).replace('"m4"', '"m6"')
    text = text.replace("q = [0.1, 0.5, 0.0, 0.5]", "q = [0.1, 0.5, 0.0, 0.5, 0.0, 0.5]")
    text = text.replace("dq = [0.0, 0.0, 0.0, 0.0]", "dq = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]")
    path = tmp_path / "six-rods.toml"
    path.write_text(text)
    return path


def _on_the_workers(stderr: str) -> bool:
    """The pool is up and a search after it reports progress: its boxes go to the workers."""
    _, _, after = stderr.partition("Dask workers")
    return re.search(r"(αM|c1|c2|cg): \d+ boxes", after) is not None
