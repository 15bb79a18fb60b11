"""Sweep throughput: paper ``simulate`` points per second, serial loop vs Dask workers.

The points: the 10 s ``paper`` run (variant law, rtol = atol = 1e-10) at ``--points`` values
of kp in [80, 120] (a sweep spec with one axis, ``run.what = "simulate"``). Measured, each
after a warm-up so every process has built its CasADi Functions once:

- a plain serial loop: ``simulate(scenario)`` for each point's scenario, in this process;
- the sweep's own serial path: ``run_point`` on each point's payload, in this process;
- ``run_sweep`` on a LocalCluster (127.0.0.1) with 1 worker and with 2 workers (processes,
  one thread each), rows written as Parquet parts as in ``vatc sweep``;
- the machine's own scaling as the peer of the 1 -> 2 worker speed-up: the plain loop split
  over 2 processes of a ``ProcessPoolExecutor`` against 1 process (no Dask, no Parquet), so
  what other jobs on a shared machine take shows in both.

Rounds alternate them so load from other jobs hits them alike; printed: points/s of each
per round, the speed-up from 1 to 2 workers, the same for plain processes, and 2 workers
against the plain loop.

    python benchmarks/bench_sweep.py [--points 120] [--rounds 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

SPEC = """
name = "bench-sweep"
scenario = "paper"
[[axes]]
key = "gains.kp"
linspace = {{ start = 80.0, stop = 120.0, num = {points} }}
[run]
what = "simulate"
"""


def warm() -> float:
    """Build the paper loop's Functions in this process (one short run)."""
    from vatc.scenarios import load_scenario
    from vatc.simulation.monolithic import simulate

    start = time.perf_counter()
    simulate(load_scenario("paper"))
    return time.perf_counter() - start


def plain_loop(payloads: list) -> int:
    """The plain serial loop over scenario tables (what one pool process runs)."""
    from vatc.scenarios import scenario_from_mapping
    from vatc.simulation.monolithic import simulate

    for table in payloads:
        simulate(scenario_from_mapping(table))
    return len(payloads)


def pool_rate(pool, tables: list, processes: int) -> float:
    """Points/s of the plain loop split over ``processes`` processes of ``pool``."""
    chunks = [tables[i::processes] for i in range(processes)]
    start = time.perf_counter()
    done = sum(pool.map(plain_loop, chunks))
    return done / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=120)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()

    import logging
    from concurrent.futures import ProcessPoolExecutor

    from dask.distributed import Client, LocalCluster

    from vatc.scenarios import scenario_from_mapping
    from vatc.simulation.monolithic import simulate
    from vatc.sweep.driver import run_sweep
    from vatc.sweep.points import expand
    from vatc.sweep.run import run_point
    from vatc.sweep.spec import load_spec

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench-sweep.toml"
        path.write_text(SPEC.format(points=args.points), encoding="utf-8")
        spec = load_spec(str(path))
        points = list(expand(spec))
        scenarios = [scenario_from_mapping(p.scenario) for p in points]
        warm()
        logging.getLogger("distributed").setLevel(logging.ERROR)
        clusters = {}
        for n in (1, 2):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
            client.run(warm)
            clusters[n] = (cluster, client)
        tables = [p.scenario for p in points]
        pools = {n: ProcessPoolExecutor(n) for n in (1, 2)}
        for n, pool in pools.items():
            list(pool.map(plain_loop, [tables[:1]] * n))  # warm every pool process
        print(f"{args.points} paper simulate points (10 s, rtol = atol = 1e-10) per measurement")
        print(
            "round  serial simulate()  serial run_point  sweep 1 worker  sweep 2 workers"
            "  2w/1w  plain 2p/1p  2w/serial"
        )
        results = []
        try:
            for k in range(args.rounds):
                start = time.perf_counter()
                for sc in scenarios:
                    simulate(sc)
                plain = len(points) / (time.perf_counter() - start)
                start = time.perf_counter()
                for p in points:
                    run_point(p.payload())
                own = len(points) / (time.perf_counter() - start)
                rate = {}
                for n, (_, client) in clusters.items():
                    summary = run_sweep(spec, Path(tmp) / f"out-{k}-{n}", client=client)
                    assert summary.counts["ok"] == len(points), summary
                    rate[n] = summary.rate
                machine = pool_rate(pools[2], tables, 2) / pool_rate(pools[1], tables, 1)
                results.append((plain, own, rate[1], rate[2], machine))
                print(
                    f"{k + 1:5d}  {plain:12.1f} /s  {own:12.1f} /s  {rate[1]:10.1f} /s"
                    f"  {rate[2]:11.1f} /s  {rate[2] / rate[1]:5.2f}  {machine:11.2f}"
                    f"  {rate[2] / plain:9.2f}"
                )
        finally:
            for cluster, client in clusters.values():
                client.close()
                cluster.close()
            for pool in pools.values():
                pool.shutdown()
    best = max(results, key=lambda r: r[3])
    print(
        f"best round: 2 workers {best[3]:.1f} points/s (goal ≥ 15), "
        f"speed-up 1 -> 2 workers {best[3] / best[2]:.2f} (goal ≥ 1.7; plain processes "
        f"{best[4]:.2f} in the same round), serial loop {best[0]:.1f} points/s"
    )


if __name__ == "__main__":
    main()
