"""``vatc verify --workers N`` against serial, measured in the same run.

    python benchmarks/bench_verify_workers.py [--scenario ur5] [--set KEY=VALUE ...]
        [--budget 36000] [--workers 2] [--repeats 2] [--constant lambda_m [--pd] | --whole]

Default: one search, the q-box search of ``--constant`` (λm{M}) with ``--budget`` boxes
(``--pd``: verified PD's search of λm{M} or λM{M} at rtol 0.02 instead, ``vatc verify``'s),
serial and on ``--workers`` LocalCluster workers alternately in this process (the cluster
started and warmed once before; each search ships its enclosure anew), ``--repeats`` times
each: the bound and boxes must be equal, the speed-up is the least serial time over the
least distributed one. Beside the wall times, the CPU seconds: of this process (the serial
search; the distributed one's loop and Dask client) and of the workers (``client.run``
of ``time.process_time``, their idle heartbeats included; and of that, the CPU in the
enclosures, ``enclose_cpu``), and the speed-up they allow on ``--workers`` free cores:
useful CPU / (client CPU + workers' CPU / N), the client's CPU counted as though none of it
overlapped the workers', the useful CPU being the serial run's or, robust to the drift of a
shared VM's CPU times between runs, the same distributed run's CPU in the enclosures. On a
shared machine the wall-time ratio is what the other users leave; the CPU ratio is what
vatc's overhead leaves.

``--whole``: each run is a fresh ``python -m vatc verify SCENARIO --json -q --no-run
--samples 200 --no-cache`` (the constants cache off: every run searches), serial
(``--workers 1``) and with ``--workers N`` alternately, so that both see the same load of a
shared machine. Reported per run: the wall time of the process, the certification stage
(``timings.certification`` of the JSON), the boxes of every constant and whether the
certified values are the serial run's (they must be: the workers evaluate the serial loop's
boxes), and the CPU of the whole process tree (the workers are vatc's children:
``RUSAGE_CHILDREN``).

Target of issue 19: a speed-up ≥ 1.7 with 2 workers on a search that runs over 30 s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import subprocess
import sys
import time
from typing import Any

KEYS = ("lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g")


def run(args: list[str]) -> tuple[float, float, dict]:
    """(wall, CPU of the whole process tree, JSON) of one ``vatc verify`` process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "vatc", "verify", *args], capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers too: reaped by vatc
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    if proc.returncode not in (0, 1, 3):
        raise SystemExit(f"vatc verify {' '.join(args)}: exit {proc.returncode}\n{proc.stderr}")
    return wall, cpu, json.loads(proc.stdout)


def _cpu(client: Any) -> tuple[float, float, float]:
    """CPU seconds so far: of this process, of every worker process, and the workers' in
    their enclosures (:func:`vatc.verification.distributed.enclose_cpu`)."""
    from vatc.verification.distributed import enclose_cpu

    workers = sum(client.run(time.process_time).values())
    return time.process_time(), workers, sum(client.run(enclose_cpu).values())


Row = tuple[float, float, float, float]  # wall, CPU here, CPU of the workers, in enclosures


def one_search(opts: argparse.Namespace) -> None:
    """The module docstring's default: one search, serial and distributed alternately."""
    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification.branch_bound import evaluated_by
    from vatc.verification.constants import matrix_objectives
    from vatc.verification.distributed import BoxPool
    from vatc.verification.matrix_bounds import maximize_matrix

    scenario = load_scenario(opts.scenario, opts.overrides)
    model = model_of(scenario.model)
    matrix = matrix_objectives(model)[opts.constant]
    budget = int(opts.budget)

    def search(boxes: int) -> tuple[float, int]:
        """(bound, boxes) of the search measured."""
        if not opts.pd:
            res = maximize_matrix(matrix, rtol=1e-2, budget=boxes)
            return res.upper, res.boxes
        from vatc.verification.verified_pd import certify_eigenvalue

        side = "lower" if opts.constant == "lambda_m" else "upper"
        found = certify_eigenvalue(trig, side, rtol=0.02, budget=boxes)
        return found.certified, found.boxes

    if opts.pd:
        from vatc.verification.constants import mass_polynomial

        trig = mass_polynomial(model)
    pool = BoxPool(workers=opts.workers, serial_seconds=0.0)
    client = pool.connect()
    rows: dict[str, list[Row]] = {"serial": [], "workers": []}
    try:
        with evaluated_by(pool):  # start the workers' imports and pickling once
            search(min(budget, 1500))
        found = set()
        for _ in range(opts.repeats):
            for label in rows:
                before = _cpu(client)
                start = time.perf_counter()
                with evaluated_by(pool) if label == "workers" else contextlib.nullcontext():
                    bound, boxes = search(budget)
                wall = time.perf_counter() - start
                after = _cpu(client)
                here, workers, enclosing = (b - a for a, b in zip(before, after, strict=True))
                rows[label].append((wall, here, workers, enclosing))
                found.add((bound, boxes))
                print(
                    f"| {label} | {wall:.1f} | {here:.1f} | {workers:.1f} | {enclosing:.1f} "
                    f"| {boxes} | {bound!r} |"
                )
    finally:
        pool.close()
    print(summary(rows, pool.size, len(found) == 1))


def summary(rows: dict[str, list[Row]], n: int, same: bool) -> str:
    """The speed-up of the least wall times, and what the CPU seconds allow on ``n`` free
    cores: the useful CPU over the distributed run's client CPU (counted as if none of it
    overlapped the workers') plus its workers' CPU shared by ``n``. The useful CPU is the
    serial run's (another run: on a shared VM the same search's CPU time varies by 1.7×) or,
    within the distributed run itself, its workers' CPU in the enclosures."""
    serial = min(r[0] for r in rows["serial"])
    spread = min(rows["workers"], key=lambda r: r[1] + r[2])
    _, client, workers, enclosing = spread
    cpu_serial = min(r[1] for r in rows["serial"])  # the idle workers' not counted
    cost = client + workers / n
    return (
        f"speed-up (wall): {serial / min(r[0] for r in rows['workers']):.2f}\n"
        f"CPU: serial {cpu_serial:.1f} s; distributed {client:.1f} s here + {workers:.1f} s "
        f"on the workers, {enclosing:.1f} s of it in the enclosures (overhead "
        f"{(client + workers - enclosing) / enclosing:.1%} of the useful CPU)\n"
        f"ideal speed-up on {n} free cores: {enclosing / cost:.2f} (same run), "
        f"{cpu_serial / cost:.2f} (against the serial run's CPU); same values: {same}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="ur5")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--budget", default="36000")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--constant", default="lambda_m")
    parser.add_argument("--pd", action="store_true")
    parser.add_argument("--whole", action="store_true")
    opts = parser.parse_args()
    if not opts.whole:
        print(
            f"{opts.constant} of {opts.scenario} {' '.join(opts.overrides)}, "
            f"{opts.budget} boxes, --workers {opts.workers}{' (verified PD)' if opts.pd else ''}"
        )
        print(
            "| run | wall [s] | CPU here [s] | CPU of the workers [s] | in enclosures [s] "
            "| boxes | bound |"
        )
        print("|---|---:|---:|---:|---:|---:|---|")
        one_search(opts)
        return
    base = [opts.scenario, "--json", "-q", "--no-run", "--samples", "200", "--no-cache"]
    base += ["--budget", opts.budget]
    for item in opts.overrides:
        base += ["--set", item]
    rows: dict[str, list] = {"serial": [], "workers": []}
    for _ in range(opts.repeats):
        for label, workers in (("serial", 1), ("workers", opts.workers)):
            extra = ["--workers", str(workers)]
            rows[label].append(run([*base, *extra]))
    print(f"vatc verify {' '.join(base)}  (workers: --workers {opts.workers})")
    print("| run | wall [s] | certification [s] | CPU, all processes [s] | boxes |")
    print("|---|---:|---:|---:|---:|")
    for label, results in rows.items():
        for wall, cpu, data in results:
            boxes = sum(data["constants"][k]["boxes"] for k in KEYS)
            cert = data["timings"]["certification"]
            print(f"| {label} | {wall:.1f} | {cert:.1f} | {cpu:.1f} | {boxes} |")
    serial = min(d["timings"]["certification"] for _, _, d in rows["serial"])
    spread = min(d["timings"]["certification"] for _, _, d in rows["workers"])
    cpu = min(c for _, c, _ in rows["workers"]) / min(c for _, c, _ in rows["serial"])
    first = rows["serial"][0][2]["constants"]
    same = all(
        (d["constants"][k]["upper"], d["constants"][k]["lower"])
        == (first[k]["upper"], first[k]["lower"])
        for _, _, d in rows["workers"] + rows["serial"]
        for k in KEYS
    )
    print(
        f"speed-up of the certification: {serial / spread:.2f}; CPU with workers / serial "
        f"(whole processes): {cpu:.2f}; same values: {same}"
    )


if __name__ == "__main__":
    main()
