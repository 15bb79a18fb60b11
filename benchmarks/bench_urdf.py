"""The URDF arms' targets (issue 11), each against the paper's two-link arm in the same run.

For ``ur5`` and ``panda`` and the peer ``paper``:

(a) model derivation + both FMUs generated and compiled: ``vatc fmu build S --out DIR`` as a
    whole process (wall and CPU seconds of the child; targets: Panda < 60 s, UR5 < 40 s);
(b) ``vatc simulate S`` for the scenario's 10 s at a 1 ms output grid, whole process
    (target: Panda < 5 s);
(c) controller and plant FMU per communication step from the C master
    benchmarks/fmu_step_harness.c (set the inputs, get the outputs, doStep h = 1 ms; targets
    for the Panda: controller < 3 µs, plant < 10 µs);
(d) the co-simulation's stepping time over 10 s at 1 ms (``Master.run().stepping_time``,
    target for the Panda: < 0.5 s).

Wall times on a shared machine swing with the load; the CPU seconds and the ratios to the
peer, measured in the same run, are the figures to compare.

    python benchmarks/bench_urdf.py [--scenarios ur5,panda] [--steps N]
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
import zipfile
from pathlib import Path

from bench_fmu_step import compile_harness
from fmpy import read_model_description

from vatc.cosim.master import Master
from vatc.scenarios import load_scenario

PEER = "paper"
TARGETS = {
    "panda": {"build": 60.0, "simulate": 5.0, "controller": 3.0, "plant": 10.0, "cosim": 0.5},
    "ur5": {"build": 40.0},
}


def _child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall s, CPU s) of a whole process."""
    cpu0, t0 = _child_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, _child_cpu() - cpu0


def harness_ns(exe: Path, fmu: Path, first_in: int, n_in: int, first_out: int, n_out: int,
               steps: int) -> float:  # fmt: skip
    """ns per step of one FMU from the C master (best of its 5 runs)."""
    unzipped = fmu.with_suffix("")
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unzipped)
    md = read_model_description(str(unzipped))
    so = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    cmd = [str(exe), "bench", str(so), md.guid, str(first_in), str(n_in), str(first_out),
           str(n_out), str(steps), (unzipped / "resources").as_uri()]  # fmt: skip
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["ns_per_step"]


def measure(name: str, work: Path, exe: Path, steps: int) -> dict:
    sc = load_scenario(name)
    n, l = sc.model.n, sc.model.n_theta
    out = work / name
    vatc = [sys.executable, "-m", "vatc"]
    build = timed([*vatc, "fmu", "build", name, "--out", str(out)])
    simulate = timed([*vatc, "simulate", name])
    # value references (docs/fmu.md): controller inputs q, dq, q_ref, dq_ref, ddq_ref (5n),
    # outputs tau, theta_hat, e, s, lambda; plant input tau (n), outputs q, dq (2n)
    ctl = harness_ns(exe, out / "controller.fmu", 0, 5 * n, 5 * n, 3 * n + l + 1, steps)
    plant = harness_ns(exe, out / "plant.fmu", 0, n, n, 2 * n, steps)
    with Master(sc, out / "controller.fmu", out / "plant.fmu") as master:
        result = master.run(progress=False)
    return {
        "n": n,
        "build": build,
        "simulate": simulate,
        "controller": ctl / 1e3,
        "plant": plant / 1e3,
        "cosim": result.stepping_time,
        "steps": result.steps,
        "sizes": {f: (out / f).stat().st_size for f in ("controller.fmu", "plant.fmu")},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="ur5,panda")
    ap.add_argument("--steps", type=int, default=20000, help="FMU steps per harness run")
    args = ap.parse_args()
    names = [PEER, *args.scenarios.split(",")]
    with tempfile.TemporaryDirectory(prefix="vatc-bench-urdf-") as tmp:
        work = Path(tmp)
        exe = compile_harness(work)
        results = {name: measure(name, work, exe, args.steps) for name in names}
    peer = results[PEER]
    print(f"URDF arms against the {PEER} arm, same run ({os.cpu_count()} cores, shared machine)")
    header = f"{'':24s}" + "".join(f"{n:>22s}" for n in names)
    print(header)

    def row(label: str, key: str, unit: str, pick=lambda v: v) -> None:
        cells = []
        for name in names:
            v = pick(results[name][key])
            ratio = "" if name == PEER else f" ({v / pick(peer[key]):.1f}x)"
            target = TARGETS.get(name, {}).get(key)
            mark = "" if target is None else (" ok" if v < target else " MISS")
            cells.append(f"{v:.3g} {unit}{ratio}{mark}")
        print(f"{label:24s}" + "".join(f"{c:>22s}" for c in cells))

    row("fmu build, wall", "build", "s", lambda v: v[0])
    row("fmu build, CPU", "build", "s", lambda v: v[1])
    row("simulate 10 s, wall", "simulate", "s", lambda v: v[0])
    row("simulate 10 s, CPU", "simulate", "s", lambda v: v[1])
    row("controller step (C)", "controller", "µs")
    row("plant step (C)", "plant", "µs")
    row("cosim stepping 10 s", "cosim", "s")
    for name in names:
        sizes = results[name]["sizes"]
        print(f"  {name}: n = {results[name]['n']}, FMU sizes " + ", ".join(
            f"{f} {s / 1024:.0f} KiB" for f, s in sizes.items()))  # fmt: skip
    targets = (
        f"{n}: " + ", ".join(f"{k} < {v:g}" for k, v in t.items()) for n, t in TARGETS.items()
    )
    print("targets (issue 11): " + "; ".join(targets))


if __name__ == "__main__":
    main()
