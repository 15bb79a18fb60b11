"""``vatc verify --workers N`` against serial, measured in the same run.

    python benchmarks/bench_verify_workers.py [--scenario ur5] [--set KEY=VALUE ...]
        [--budget 8000] [--workers 2] [--repeats 2] [--constant lambda_m | --whole]

Default: one search, the q-box search of ``--constant`` (λm{M}) with ``--budget`` boxes,
serial and on ``--workers`` LocalCluster workers alternately in this process (the cluster
started and warmed once before; each search ships its enclosure anew), ``--repeats`` times
each: the bound and boxes must be equal, the speed-up is the least serial time over the
least distributed one.

``--whole``: each run is a fresh ``python -m vatc verify SCENARIO --json -q --no-run
--samples 200 --no-cache`` (the constants cache off: every run searches), serial and with
``--workers N`` alternately, so that both see the same load of a shared machine. Reported
per run: the wall time of the process, the certification stage (``timings.certification``
of the JSON), the boxes of every constant and whether the certified values are the serial
run's (they must be: the workers evaluate the serial loop's boxes).

Target of issue 19: a speed-up ≥ 1.7 with 2 workers on a search that runs over 30 s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import time

KEYS = ("lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g")


def run(args: list[str]) -> tuple[float, dict]:
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "vatc", "verify", *args], capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1, 3):
        raise SystemExit(f"vatc verify {' '.join(args)}: exit {proc.returncode}\n{proc.stderr}")
    return wall, json.loads(proc.stdout)


def one_search(opts: argparse.Namespace) -> None:
    """The module docstring's default: one search, serial and distributed alternately."""
    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification.branch_bound import evaluated_by
    from vatc.verification.constants import matrix_objectives
    from vatc.verification.distributed import BoxPool
    from vatc.verification.matrix_bounds import maximize_matrix

    scenario = load_scenario(opts.scenario, opts.overrides)
    matrix = matrix_objectives(model_of(scenario.model))[opts.constant]
    budget = int(opts.budget)
    pool = BoxPool(workers=opts.workers, serial_seconds=0.0)
    pool.connect()
    try:
        with evaluated_by(pool):  # start the workers' imports and pickling once
            maximize_matrix(matrix, rtol=1e-2, budget=min(budget, 1500))
        times: dict[str, list[float]] = {"serial": [], "workers": []}
        found = set()
        for _ in range(opts.repeats):
            for label in times:
                start = time.perf_counter()
                with evaluated_by(pool) if label == "workers" else contextlib.nullcontext():
                    res = maximize_matrix(matrix, rtol=1e-2, budget=budget)
                times[label].append(time.perf_counter() - start)
                found.add((res.upper, res.boxes))
                print(f"| {label} | {times[label][-1]:.1f} | {res.boxes} | {res.upper!r} |")
    finally:
        pool.close()
    print(
        f"speed-up: {min(times['serial']) / min(times['workers']):.2f}; same values: "
        f"{len(found) == 1}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="ur5")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--budget", default="8000")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--constant", default="lambda_m")
    parser.add_argument("--whole", action="store_true")
    opts = parser.parse_args()
    if not opts.whole:
        print(
            f"{opts.constant} of {opts.scenario} {' '.join(opts.overrides)}, "
            f"{opts.budget} boxes, --workers {opts.workers}"
        )
        print("| run | seconds | boxes | bound |\n|---|---|---|---|")
        one_search(opts)
        return
    base = [opts.scenario, "--json", "-q", "--no-run", "--samples", "200", "--no-cache"]
    base += ["--budget", opts.budget]
    for item in opts.overrides:
        base += ["--set", item]
    rows: dict[str, list] = {"serial": [], "workers": []}
    for _ in range(opts.repeats):
        for label, extra in (("serial", []), ("workers", ["--workers", str(opts.workers)])):
            wall, data = run([*base, *extra])
            rows[label].append((wall, data))
    print(f"vatc verify {' '.join(base)}  (workers: --workers {opts.workers})")
    print("| run | wall [s] | certification [s] | boxes |")
    print("|---|---|---|---|")
    for label, results in rows.items():
        for wall, data in results:
            boxes = sum(data["constants"][k]["boxes"] for k in KEYS)
            cert = data["timings"]["certification"]
            print(f"| {label} | {wall:.1f} | {cert:.1f} | {boxes} |")
    serial = min(d["timings"]["certification"] for _, d in rows["serial"])
    spread = min(d["timings"]["certification"] for _, d in rows["workers"])
    first = rows["serial"][0][1]["constants"]
    same = all(
        (d["constants"][k]["upper"], d["constants"][k]["lower"])
        == (first[k]["upper"], first[k]["lower"])
        for _, d in rows["workers"] + rows["serial"]
        for k in KEYS
    )
    print(f"speed-up of the certification: {serial / spread:.2f}; same values: {same}")


if __name__ == "__main__":
    main()
