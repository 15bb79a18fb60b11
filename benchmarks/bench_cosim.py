"""Co-simulation steps per second, and the accuracy of the co-simulation against CVODES.

    python benchmarks/bench_cosim.py              # speed: the paper run, 10 s at 1 ms
    python benchmarks/bench_cosim.py --accuracy   # max |Δq|, |Δθ̂| vs CVODES for H = 10 … 0.1 ms,
                                                  # both exchange orders
    python benchmarks/bench_cosim.py --cache      # vatc cosim with a cold vs a warm FMU cache

Speed, all in this process, on the same 10 000 steps:

- ``native``: ``vatc.cosim.master.Master`` over the native (CasADi C) FMUs;
- ``naive fmpy loop``: the same FMUs through fmpy's convenience ``setReal``/``getReal``/
  ``doStep`` (lists, ctypes arrays built on every call), the usual way to write a master;
- ``pythonfmu``: the same master with a pythonfmu build of the controller
  (benchmarks/pythonfmu_controller.py: the CasADi Functions of the native controller, its
  RK4 step with the first-order input extrapolation, evaluated in Python) and the native
  plant;
- ``CVODES``: the monolithic reference ``vatc.simulation.monolithic.simulate`` (no FMUs).

Stepping time is the loop only (FMUs loaded and initialised, traces not yet sent); the best
of several repeats is reported.

Cache (``--cache``): ``vatc cosim paper`` (10 s at 1 ms) as a whole process and in process
(``vatc.cosim.runs.record_runs``), first with an empty FMU cache (the FMUs are built) and
then with the entry in place (the same FMUs reused), each in a fresh private cache folder.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pythonfmu_controller import build_pythonfmu_controller

from vatc.cosim.master import Master, common_grid, wired_first
from vatc.fmu_build import build_fmus
from vatc.fmu_build.variables import controller_layout, plant_layout
from vatc.scenarios import load_scenario
from vatc.simulation.monolithic import simulate


def run_master(scenario, controller, plant, step=None):
    with Master(scenario, controller, plant, step=step) as master:
        return master.run(progress=False)


def naive_loop(scenario, controller, plant) -> float:
    """The same exchange with fmpy's convenience API: stepping time in s."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    n = scenario.model.n
    ctl_io, pl_io = controller_layout(scenario.model), plant_layout(scenario.plant_model())
    fmus, unzipped = [], []
    for path in (controller, plant):
        md = read_model_description(str(path))
        unzipped.append(extract(str(path)))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped[-1],
                        modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
        fmu.instantiate()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmus.append((fmu, vr))
    (ctl, cvr), (pl, pvr) = fmus
    ctl.setBoolean([cvr["builtin_reference"]], [False])
    for fmu in (ctl, pl):
        fmu.setupExperiment(startTime=0.0, stopTime=scenario.horizon)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    h, steps = scenario.step, scenario.n_steps
    t_grid = np.arange(steps + 1) * h
    refs = np.vstack([np.array(r) for r in scenario.trajectory.function(t_grid.reshape(1, -1))])
    # the master's rows: the plant's outputs first among the controller's inputs, its inputs
    # (tau) first among the controller's outputs
    c_in = [cvr[v] for v in wired_first(pl_io.outputs, ctl_io.inputs).names]
    c_out = [cvr[v] for v in wired_first(pl_io.inputs, ctl_io.outputs).names]
    p_out = [pvr[v] for v in pl_io.outputs.names]
    p_in = [pvr[v] for v in pl_io.inputs.names]
    start = time.perf_counter()
    for k in range(steps):
        x = pl.getReal(p_out)
        ctl.setReal(c_in, x + refs[:, k].tolist())
        y = ctl.getReal(c_out)
        pl.setReal(p_in, y[:n])
        ctl.doStep(k * h, h)
        pl.doStep(k * h, h)
    elapsed = time.perf_counter() - start
    for fmu, _ in fmus:
        fmu.terminate()
        fmu.freeInstance()
    for folder in unzipped:  # fmpy's extract() leaves its temporary folder to the caller
        shutil.rmtree(folder, ignore_errors=True)
    return elapsed


def best(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        out = fn()
        times.append(out.stepping_time if hasattr(out, "stepping_time") else out)
    return min(times), out


def speed() -> None:
    sc = load_scenario("paper")
    steps = sc.n_steps
    with tempfile.TemporaryDirectory(prefix="vatc-bench-cosim-") as tmp:
        tmp = Path(tmp)
        paths = build_fmus(sc, tmp / "native")
        # the master feeds q_d, as to the native controller (whose built-in reference it
        # switches off)
        py_controller = build_pythonfmu_controller("paper", tmp / "py", builtin_reference=False)
        t_native, native = best(lambda: run_master(sc, paths.controller, paths.plant), 5)
        t_naive, _ = best(lambda: naive_loop(sc, paths.controller, paths.plant), 3)
        t_py, py = best(lambda: run_master(sc, py_controller, paths.plant), 2)

        def cvodes():
            start = time.perf_counter()
            simulate(sc)
            return time.perf_counter() - start

        t_cvodes, _ = best(cvodes, 3)
    dq = float(np.max(np.abs(native.q - py.q)))
    rows = [
        ("native FMUs, vatc master", t_native),
        ("native FMUs, naive fmpy loop", t_naive),
        ("pythonfmu controller + native plant, vatc master", t_py),
        ("monolithic CVODES (vatc simulate, no FMUs)", t_cvodes),
    ]
    print(f"paper scenario, {sc.horizon:g} s at H = {sc.step * 1e3:g} ms = {steps} steps")
    print(f"{'run':<52} {'time (s)':>9} {'steps/s':>11} {'native is':>10}")
    for label, t in rows:
        print(f"{label:<52} {t:9.4f} {steps / t:11,.0f} {t / t_native:9.1f}×")
    print(f"native vs pythonfmu traces: max |Δq| = {dq:.2e} rad (same numerics)")
    print(
        f"goals: native ≥ 2× pythonfmu: {t_py / t_native:.1f}× "
        f"({'met' if t_py >= 2 * t_native else 'NOT met'}); "
        f"10 000 steps < 0.1 s: {t_native:.4f} s ({'met' if t_native < 0.1 else 'NOT met'})"
    )


#: (label, order, controller's built-in reference): both orders use it (vatc cosim, and an
#: engine running system.ssp); Gauss–Seidel with the master's q_d (extrapolated over the
#: step) separates the effect of the reference's source from that of the order
ACCURACY_RUNS = (
    ("Gauss–Seidel, master's q_d", "gauss-seidel", False),
    ("Gauss–Seidel", "gauss-seidel", True),
    ("Jacobi", "jacobi", True),
)


def accuracy() -> None:
    from vatc.cosim.master import scenario_parameters

    sc = load_scenario("paper")
    ref = simulate(sc)
    steps_ms = [10, 5, 2, 1, 0.5, 0.1]
    rows = []

    def configure(builtin):
        def set_all(controller, plant):
            values = scenario_parameters(sc, "controller", builtin_reference=builtin)
            controller.set_parameters(values)
            plant.set_parameters(scenario_parameters(sc, "plant"))

        return set_all

    with tempfile.TemporaryDirectory(prefix="vatc-acc-cosim-") as tmp:
        paths = build_fmus(sc, Path(tmp))
        for h_ms in steps_ms:
            h = h_ms * 1e-3
            row = [h_ms]
            for _, order, builtin in ACCURACY_RUNS:
                with Master(sc, paths.controller, paths.plant, step=h, order=order,
                            configure=configure(builtin)) as master:  # fmt: skip
                    res = master.run(progress=False)
                k, kr = common_grid(len(res.time), h, sc.step)
                dq = float(np.max(np.abs(res.q[k] - ref.q[kr])))
                dth = float(np.max(np.abs(res.theta_hat[k] - ref.theta_hat[kr])))
                row.append((dq, dth, float(res.theta_hat[-1, 0]), res.fault))
            rows.append(row)
    print(f"paper scenario, {sc.horizon:g} s; reference: CVODES (rtol = atol = 1e-10) on the "
          f"{sc.step * 1e3:g} ms grid, θ̂(10) = {ref.theta_hat[-1, 0]:.4f}; compared at the "
          "common grid points; cells: max abs Δq (rad) / max abs Δθ̂ (kg) / θ̂(10)")  # fmt: skip
    print("| H (ms) | " + " | ".join(label for label, _, _ in ACCURACY_RUNS) + " |")
    print("|---:|" + "---:|" * len(ACCURACY_RUNS))
    for h_ms, *cols in rows:
        cells = []
        for dq, dth, theta_end, fault in cols:
            stop = "" if fault is None else f" (stopped: {fault.status} at {fault.time:g} s)"
            cells.append(f"{dq:.3e} / {dth:.3e} / {theta_end:.4f}{stop}")
        print(f"| {h_ms:g} | " + " | ".join(cells) + " |")


def cache() -> None:
    """vatc cosim with an empty FMU cache, then with the entry in place."""
    import os
    import subprocess

    from vatc.cosim.runs import record_runs

    sc = load_scenario("paper")
    vatc = [sys.executable, "-m", "vatc", "cosim", "paper", "--no-progress"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="vatc-bench-cache-") as tmp:
        for i in range(3):  # whole process: cold (fresh cache), then warm
            env = {**os.environ, "VATC_CACHE_DIR": f"{tmp}/process{i}"}
            times = []
            for _ in range(2):
                start = time.perf_counter()
                subprocess.run(vatc, env=env, check=True, capture_output=True)
                times.append(time.perf_counter() - start)
            rows.append(("process", *times))
        for i in range(3):  # in process (casadi, fmpy, the model already loaded)
            os.environ["VATC_CACHE_DIR"] = f"{tmp}/inproc{i}"
            times = []
            for _ in range(2):
                start = time.perf_counter()
                record_runs([("", sc)], progress=False)
                times.append(time.perf_counter() - start)
            rows.append(("in process", *times))
    print("vatc cosim paper (10 s at 1 ms): cold = empty FMU cache (both FMUs built), "
          "warm = the cached FMUs; best of 3 fresh caches")  # fmt: skip
    print("| run | cold (s) | warm (s) | speed-up |")
    print("|---|---:|---:|---:|")
    for what in ("process", "in process"):
        cold = min(r[1] for r in rows if r[0] == what)
        warm = min(r[2] for r in rows if r[0] == what)
        print(f"| {what} | {cold:.3f} | {warm:.3f} | {cold / warm:.1f}× |")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--accuracy", action="store_true", help="the accuracy table instead")
    parser.add_argument("--cache", action="store_true", help="the FMU cache: cold vs warm")
    args = parser.parse_args()
    sys.exit(accuracy() if args.accuracy else cache() if args.cache else speed())
