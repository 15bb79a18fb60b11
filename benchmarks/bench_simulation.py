"""Reference simulation: CVODES (vatc) vs scipy.integrate.solve_ivp (LSODA), same run.

The 10 s ``paper`` run (variant law) at rtol = atol = 1e-10 on the 1 ms output grid, both
integrators on the right-hand side of the same CasADi Function (``closed_loop(...).rhs``);
LSODA also gets the exact Jacobian of that Function, as CVODES does. Prints both wall times
(best of ``--repeat``), their ratio and the largest difference between the trajectories.

    python benchmarks/bench_simulation.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from vatc.scenarios import load_scenario
from vatc.simulation.reference import ATOL, RTOL, closed_loop, simulate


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario("paper")
    simulate(scenario.replace(horizon=0.1))  # build and cache the Functions first
    t_cvodes, ref = best_of(args.repeat, lambda: simulate(scenario))
    problem = scipy_problem(scenario)
    t_lsoda, (x_lsoda, nfev) = best_of(args.repeat, lambda: run_scipy(problem))
    x_cvodes = np.hstack([ref.q, ref.dq, ref.theta_hat])
    diff = np.abs(x_cvodes - x_lsoda)
    n = ref.q.shape[1]
    print(f"paper, 10 s, rtol = atol = {RTOL:g}, {len(ref.time)} output points")
    print(f"CVODES (vatc.simulate)      {t_cvodes * 1e3:9.1f} ms")
    print(f"scipy solve_ivp LSODA       {t_lsoda * 1e3:9.1f} ms   ({nfev} RHS calls)")
    print(f"ratio LSODA / CVODES        {t_lsoda / t_cvodes:9.1f}")
    print(f"max |q_CVODES - q_LSODA|    {diff[:, :n].max():9.2e} rad")
    print(f"max |dq_CVODES - dq_LSODA|  {diff[:, n : 2 * n].max():9.2e} rad/s")
    print(f"max |θ̂_CVODES - θ̂_LSODA|    {diff[:, 2 * n :].max():9.2e}")


if __name__ == "__main__":
    main()
