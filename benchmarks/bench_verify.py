"""Cold ``vatc verify``, whole process: the paper arm and planar arms of 3, 4 and 6 links.

    python benchmarks/bench_verify.py [--repeats 3] [--links 2,3,4,6,3r,4r] [--six-budget '']
    python benchmarks/bench_verify.py --repeats 1 --links 6r,10,ur5,panda   # issue 19's arms

Each run is a fresh interpreter (``python -m vatc verify SCENARIO --json -q``): imports,
model construction, certification of the constants, conditions, the Lyapunov search and the
reference simulation for the invariance check. The process reports its own stage timings
and, per constant, the method, the boxes and the seconds of its search (``--json``); this
script adds the child's CPU seconds and the load average before and after. Arms:

- 2: the shipped ``paper`` scenario (exact search; goal ≤ 3 s, gaps ≤ 0.1 %);
- 3, 4: the shipped ``study-3link``, ``study-4link`` (uniform rods, absolute angles: the
  planar closed forms; goal < 20 s for 4);
- 6: six uniform rods written to a temporary scenario here (goal < 120 s);
- 3r, 4r: the same study arms with ``--set model.angles=relative`` (the closed forms need
  absolute angles: the q-box method), for comparison;
- 6r: the six rods with ``model.angles=relative`` (goal < 120 s, issue 19);
- 10: ten uniform rods with absolute angles (goal < 60 s, issue 19);
- ur5, panda: the shipped URDF scenarios (goals < 120 s and < 300 s, gaps ≤ 5 %, issue 19;
  they need the ``robots`` extra).

Targets of issue 10: every constant converged, certified-to-attained gap ≤ 2 % (3, 4 links)
and ≤ 5 % (6 links). The peer measured in the same run is the interpreter start-up
(``python -c "import vatc.cli"``). The machine is shared: each figure is the minimum over
the repeats (the run least disturbed by the other processes).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOALS = {
    "2": 3.0,
    "3": 20.0,
    "4": 20.0,
    "6": 120.0,
    "3r": 20.0,
    "4r": 10.0,
    "6r": 120.0,
    "10": 60.0,
    "ur5": 120.0,
    "panda": 300.0,
}
GAP_GOALS = {
    "2": 0.001,
    "3": 0.02,
    "4": 0.02,
    "6": 0.05,
    "3r": 0.02,
    "4r": 0.02,
    "6r": 0.02,
    "10": 0.05,
    "ur5": 0.05,
    "panda": 0.05,
}
ONCE_NOT = ("2", "3", "4", "3r", "4r")  # the others run once (minutes each)
KEYS = ("lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g")
#: the stages after the certification (the process's own timings, wall seconds)
STAGES = ("sampled_certified", "lyapunov", "decrease_certificate", "invariance")

SIX_LINKS = """
name = "bench-6link"
description = "six uniform rods (bench_verify.py)"
horizon = 10.0
step = 0.0002
gamma_bar = 3.0

[model]
name = "rods-6"
angles = "absolute"
gravity = 9.81
gravity_direction = "hanging"
unknown = ["m6"]
links = [
    { m = 6.0, l = 0.5, shape = "uniform_rod" },
    { m = 4.0, l = 0.45, shape = "uniform_rod" },
    { m = 3.0, l = 0.4, shape = "uniform_rod" },
    { m = 2.0, l = 0.35, shape = "uniform_rod" },
    { m = 1.5, l = 0.3, shape = "uniform_rod" },
    { m = 1.0, l = 0.25, shape = "uniform_rod" },
]

[trajectory]
kind = "sine_cosine"
amplitude = 0.5
omega = 1.0

[gains]
kp = 200.0
kv = 150.0
alpha = 4.0
gamma = [1.0]

[initial]
q = [0.1, 0.5, 0.0, 0.5, 0.0, 0.5]
dq = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
theta_hat = [0.7]

[lambda_schedule]
kind = "exponential"
a = 5.0
b = 1.0
"""


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(args: list[str]) -> tuple[float, str, float]:
    """(wall seconds, stdout, CPU seconds of the child)."""
    start, cpu = time.perf_counter(), _children_cpu()
    proc = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1, 3):
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall, proc.stdout, _children_cpu() - cpu


def _scenario(arm: str, tmp: Path) -> list[str]:
    """The scenario argument (and overrides) of arm ``arm`` (module docstring)."""
    if arm == "2":
        return ["paper"]
    if arm in ("3", "4"):
        return [f"study-{arm}link"]
    if arm in ("3r", "4r"):
        return [f"study-{arm[0]}link", "--set", "model.angles=relative"]
    if arm in ("ur5", "panda"):
        return [arm]
    if arm == "10":
        path = tmp / "bench-10link.toml"
        path.write_text(ten_links())
        return [str(path)]
    path = tmp / "bench-6link.toml"
    path.write_text(SIX_LINKS)
    return [str(path)] + (["--set", "model.angles=relative"] if arm == "6r" else [])


def ten_links() -> str:
    """The six-rod scenario grown to ten rods (masses 6 .. 0.6 kg, lengths 0.5 .. 0.2 m)."""
    rods = ",\n".join(
        f'    {{ m = {6.0 - 0.6 * k:.1f}, l = {0.5 - k / 30:.4f}, shape = "uniform_rod" }}'
        for k in range(10)
    )
    text = SIX_LINKS.replace('name = "bench-6link"', 'name = "bench-10link"')
    text = text.replace('name = "rods-6"', 'name = "rods-10"').replace('"m6"', '"m10"')
    text = text.replace("six uniform rods", "ten uniform rods")
    head, rest = text.split("links = [\n", 1)
    text = head + "links = [\n" + rods + ",\n]\n" + rest.split("]\n", 1)[1]
    zeros = ", ".join(["0.0"] * 10)
    text = text.replace("q = [0.1, 0.5, 0.0, 0.5, 0.0, 0.5]", f"q = [{zeros}]")
    return text.replace("dq = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", f"dq = [{zeros}]")


def measure(arm: str, repeats: int, tmp: Path, six_budget: str) -> dict:
    """min over the repeats of the wall time, and the JSON of the fastest run."""
    py = sys.executable
    # --no-cache: cold, every run certifies (the constants cache would serve the repeats)
    verify = [py, "-m", "vatc", "verify", *_scenario(arm, tmp), "--json", "-q", "--no-cache"]
    if arm == "6" and six_budget:
        verify += ["--budget", six_budget]
    best_wall, best_doc, best_cpu = float("inf"), None, float("inf")
    for _ in range(repeats):
        wall, out, cpu = _run(verify)
        if wall < best_wall:
            best_wall, best_doc, best_cpu = wall, json.loads(out), cpu
    return {"wall": best_wall, "doc": best_doc, "cpu": best_cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--links", default="2,3,4,6,3r,4r")
    parser.add_argument(
        "--six-budget",
        default="",
        help="--budget of the 6-link run (default: the default box budget)",
    )
    ns = parser.parse_args()
    links = ns.links.split(",")
    py = sys.executable
    start_up = min(_run([py, "-c", "import vatc.cli"])[0] for _ in range(ns.repeats))
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        runs = {
            arm: measure(arm, ns.repeats if arm in ONCE_NOT else 1, Path(tmp), ns.six_budget)
            for arm in links
        }
    print(f"cold `vatc verify`, whole process, min of {ns.repeats} runs (shared machine)")
    print(f"load average before {load[0]:.2f}, after {os.getloadavg()[0]:.2f}\n")
    print(
        "| links | scenario | verdict | whole process (s) | CPU (s) | goal "
        "| certification (s) | " + " | ".join(STAGES) + " |"
    )
    print("|---|---|---|---|---|---|---|" + "---|" * len(STAGES))
    for n, r in runs.items():
        doc, wall = r["doc"], r["wall"]
        goal = GOALS.get(n, float("inf"))
        met = "met" if wall < goal else "NOT met"
        timings = doc["timings"]
        stages = " | ".join(f"{timings.get(k, 0.0):.2f}" for k in STAGES)
        print(
            f"| {n} | {doc['scenario']} | {doc['status']} | {wall:.2f} | {r['cpu']:.2f} "
            f"| < {goal:g} s: {met} | {timings['certification']:.2f} | {stages} |"
        )
    print(f"\ninterpreter + imports (peer): {start_up:.2f} s\n")
    print("per constant: method, boxes, seconds, certified-to-attained gap, converged\n")
    header = " | ".join(f"{k}" for k in KEYS)
    print(f"| links | {header} |")
    print("|---|" + "---|" * len(KEYS))
    for n, r in runs.items():
        cells = []
        for k in KEYS:
            c = r["doc"]["constants"][k]
            mark = "" if c["converged"] else " **not converged**"
            over = " (> goal)" if c["relative_gap"] > GAP_GOALS.get(n, 1) else ""
            gap = 100 * c["relative_gap"]
            gap_text = f"{gap:.2f} %" if gap < 1000 else "> 1000 %"
            cells.append(
                f"{c['method']}, {c['boxes']} boxes, {c['seconds']:.2f} s, {gap_text}{over}{mark}"
            )
        print(f"| {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
