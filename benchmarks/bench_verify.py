"""Cold ``vatc verify`` on the paper scenario, whole process, and where the time goes.

    python benchmarks/bench_verify.py [--repeats 5]

Each run is a fresh interpreter (``python -m vatc verify --json -q``): imports, model
construction, certification of the constants (interval branch and bound + IPOPT polish),
conditions, the Lyapunov search (sampling + IPOPT) and the reference simulation for the
invariance check. The process reports its own stage timings in ``--json``; the peers,
measured in the same run, are

- ``import``: ``python -c "import vatc.cli"`` (interpreter, casadi, numpy, click start-up),
- ``--no-run``: the same verification without the invariance simulation.

Goal: the whole process under 5 s on the 2-core CI machine. The median of the repeats is
reported (first run included: the page cache is warm after the first anyway).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

GOAL_SECONDS = 5.0


def _run(args: list[str]) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall, proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenario", default="paper")
    ns = parser.parse_args()
    py = sys.executable
    verify = [py, "-m", "vatc", "verify", ns.scenario, "--json", "-q"]
    rows: dict[str, list[float]] = {"full": [], "no_run": [], "import": []}
    stages: dict[str, list[float]] = {}
    for _ in range(ns.repeats):
        wall, out = _run(verify)
        rows["full"].append(wall)
        for key, value in json.loads(out)["timings"].items():
            stages.setdefault(key, []).append(value)
        rows["no_run"].append(_run([*verify, "--no-run"])[0])
        rows["import"].append(_run([py, "-c", "import vatc.cli"])[0])
    med = {k: statistics.median(v) for k, v in rows.items()}
    smed = {k: statistics.median(v) for k, v in stages.items()}
    full = med["full"]
    print(f"`vatc verify {ns.scenario}`, cold, whole process: median of {ns.repeats} runs\n")
    print("| what | seconds | share of the whole process |")
    print("|---|---|---|")
    print(f"| whole process (`vatc verify --json`) | {full:.2f} | 100 % |")
    print(
        f"| interpreter + imports (`python -c 'import vatc.cli'`) | {med['import']:.2f} "
        f"| {100 * med['import'] / full:.0f} % |"
    )
    for key, label in (
        ("certification", "certification of the constants (B&B + IPOPT polish)"),
        ("lyapunov", "Lyapunov search (sampling + IPOPT), both forms"),
        ("invariance", "invariance: reference simulation + V(t)"),
    ):
        if key in smed:
            print(f"| {label} | {smed[key]:.2f} | {100 * smed[key] / full:.0f} % |")
    print(
        f"| peer: whole process with `--no-run` | {med['no_run']:.2f} "
        f"| {100 * med['no_run'] / full:.0f} % |"
    )
    print()
    print(f"whole process / import start-up: {full / med['import']:.1f}×")
    print(
        f"goal < {GOAL_SECONDS:g} s: {'met' if full < GOAL_SECONDS else 'NOT met'} ({full:.2f} s)"
    )


if __name__ == "__main__":
    main()
