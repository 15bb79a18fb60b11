"""Monolithic simulation: vatc's ``simulate`` against a bare CasADi CVODES call and scipy LSODA.

The 10 s ``paper`` run (variant law) at rtol = atol = 1e-10 on the 1 ms output grid (10 001
points). Three ways, all on the right-hand side of the same CasADi Function
(``closed_loop(...).rhs``):

- ``vatc.simulation.monolithic.simulate``: the whole call (chunked CVODES with divergence
  checks, then τ, q̃, λ, q_d on the grid, the SimulationResult);
- the anchor: one bare ``casadi.integrator("cvodes")`` call over the same grid with the same
  tolerances, states only (and, second line, with the states converted to numpy);
- scipy ``solve_ivp(LSODA)`` with the exact Jacobian of the same Function.

Each round times simulate, the bare call and the bare call with conversion back to back,
``--repeat`` times, and keeps the best of each (LSODA: best of a third as many), so load from
other jobs on the machine hits them alike; printed: every round's times and ratios, and the
largest differences between the trajectories.

    python benchmarks/bench_simulation.py [--repeat 5] [--rounds 3]
    python benchmarks/bench_simulation.py --startup   # what `vatc simulate` imports

``--startup`` runs ``python -X importtime -m vatc simulate paper --json`` in a fresh process
(best of ``--repeat``) and prints its wall time, the cumulative import time of each
top-level package it loaded, and whether fmpy, rerun, the verification package, dask,
pyarrow or matplotlib were loaded (they should not be).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from vatc.scenarios import load_scenario
from vatc.simulation.monolithic import ATOL, RTOL, closed_loop, simulate


def scipy_problem(scenario):
    """(f, jac, x0, grid) for solve_ivp, wrapping the simulator's own rhs Function."""
    loop = closed_loop(scenario)
    p = loop.parameters(scenario)
    t, x = ca.SX.sym("t"), ca.SX.sym("x", loop.rhs.size1_in(1))
    u = np.zeros(loop.n)
    xdot = loop.rhs(t, x, u, p)
    f = ca.Function("f", [t, x], [xdot])
    jac = ca.Function("rhs_jacobian", [t, x], [ca.jacobian(xdot, x)])
    x0 = np.concatenate([scenario.q0, scenario.dq0, scenario.theta_hat0])
    grid = np.arange(scenario.n_steps + 1) * scenario.step
    return f, jac, x0, grid


def bare_cvodes(scenario):
    """(integrator, x0): one CasADi CVODES Function over the whole grid, same ODE and tolerances."""
    loop = closed_loop(scenario)
    p = loop.parameters(scenario)
    t, x = ca.SX.sym("t"), ca.SX.sym("x", loop.rhs.size1_in(1))
    ode = loop.rhs(t, x, np.zeros(loop.n), p)
    grid = [scenario.step * (k + 1) for k in range(scenario.n_steps)]
    opts = {"abstol": ATOL, "reltol": RTOL, "max_num_steps": 200_000}
    integrator = ca.integrator("bare", "cvodes", {"t": t, "x": x, "ode": ode}, 0.0, grid, opts)
    x0 = np.concatenate([scenario.q0, scenario.dq0, scenario.theta_hat0])
    return integrator, x0


def run_scipy(problem, method: str = "LSODA"):
    f, jac, x0, grid = problem
    sol = solve_ivp(
        lambda tt, xx: np.asarray(f(tt, xx)).ravel(),
        (0.0, grid[-1]),
        x0,
        method=method,
        t_eval=grid,
        rtol=RTOL,
        atol=ATOL,
        jac=lambda tt, xx: np.asarray(jac(tt, xx)),
    )
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y.T, sol.nfev


def best_of(repeat: int, fn):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


MONOLITHIC = "vatc.simulation.monolithic"
NOT_FOR_SIMULATE = ("fmpy", "rerun", "vatc.verification", "dask", "pyarrow", "matplotlib")


def startup(repeat: int) -> None:
    """Wall time and top-level imports of ``vatc simulate paper --json`` in a fresh process."""
    argv = [sys.executable, "-X", "importtime", "-m", "vatc", "simulate", "paper", "--json"]
    best, log = float("inf"), ""
    for _ in range(repeat):
        start = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - start
        if wall < best:
            best, log = wall, done.stderr
    cumulative: dict[str, int] = {}
    for line in log.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \|\s*(\S+)", line)
        if m:
            cumulative.setdefault(m.group(2), int(m.group(1)))  # a module is imported once
    loaded = set(cumulative)
    print(f"vatc simulate paper --json, fresh process: {best:.2f} s (best of {repeat})")
    for name in ("vatc.cli", "click", "numpy", "casadi", "vatc.scenarios", MONOLITHIC):
        print(f"  import {name:28s} {cumulative.get(name, 0) / 1e3:7.1f} ms (cumulative)")
    for name in NOT_FOR_SIMULATE:
        hit = any(m == name or m.startswith(name + ".") for m in loaded)
        print(f"  {name:20s} {'LOADED' if hit else 'not loaded'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--startup", action="store_true", help="measure the start-up instead")
    args = parser.parse_args()
    if args.startup:
        startup(args.repeat)
        return
    scenario = load_scenario("paper")
    ref = simulate(scenario)  # builds and caches the Functions
    integrator, x0 = bare_cvodes(scenario)
    problem = scipy_problem(scenario)
    bare_out = integrator(x0=x0)
    x_lsoda, nfev = run_scipy(problem)
    print(f"paper, 10 s, rtol = atol = {RTOL:g}, {len(ref.time)} output points")
    print("round  simulate   bare call  bare+numpy  LSODA      simulate/bare  /bare+numpy")
    ratios = []
    for k in range(args.rounds):
        sim, bare, conv = [], [], []
        for _ in range(args.repeat):  # paired: each repeat times all three back to back
            for times, fn in (
                (sim, lambda: simulate(scenario)),
                (bare, lambda: integrator(x0=x0)),
                (conv, lambda: np.array(integrator(x0=x0)["xf"])),
            ):
                start = time.perf_counter()
                fn()
                times.append(time.perf_counter() - start)
        t_sim, t_bare, t_conv = min(sim), min(bare), min(conv)
        t_lsoda, _ = best_of(max(1, args.repeat // 3), lambda: run_scipy(problem))
        ratios.append((t_sim / t_bare, t_sim / t_conv))
        print(
            f"{k + 1:5d}  {t_sim * 1e3:6.1f} ms  {t_bare * 1e3:6.1f} ms  {t_conv * 1e3:7.1f} ms"
            f"  {t_lsoda * 1e3:6.1f} ms  {t_sim / t_bare:13.2f}  {t_sim / t_conv:11.2f}"
        )
    best = min(r[0] for r in ratios)
    print(f"simulate / bare CVODES call: best {best:.2f}, worst {max(r[0] for r in ratios):.2f}")
    x_sim = np.hstack([ref.q, ref.dq, ref.theta_hat])
    x_bare = np.vstack([x0, np.array(bare_out["xf"]).T])
    n = ref.q.shape[1]
    for label, other in (("bare CVODES", x_bare), ("LSODA", x_lsoda)):
        diff = np.abs(x_sim - other)
        print(
            f"max |simulate - {label}|: q {diff[:, :n].max():.2e} rad, "
            f"dq {diff[:, n : 2 * n].max():.2e} rad/s, θ̂ {diff[:, 2 * n :].max():.2e}"
        )
    print(f"LSODA right-hand-side calls: {nfev}")


if __name__ == "__main__":
    main()
