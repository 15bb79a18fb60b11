"""The largest FMU communication step at which the co-simulation still converges.

Bisection over H = horizon/N (N an integer, so H divides the horizon as ``vatc cosim``
requires): a run converges when it ends without a fault (no divergence) and ‖q̇(t)‖ stays
within γ̄ (A2). Prints the bracket and, beside it, the certified h* and the indicative
linearised limit of ``vatc verify``:

    python benchmarks/bisect_cosim_step.py [SCENARIO] [--horizon T] [--lo H] [--hi H]

Defaults: paper-suggested over its full horizon, bracket [0.5 ms, 1 ms]. Each run at 0.5 ms
is 20000 steps (a few seconds); the bisection takes about ten runs.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np


def converges(scenario, fmus, n_steps: int) -> tuple[bool, str]:
    from vatc.cosim.master import Master

    step = scenario.horizon / n_steps
    with Master(scenario, fmus.controller, fmus.plant, step=step) as master:
        result = master.run(progress=False)
    speed = float(np.max(result.dq_norm)) if result.dq_norm.size else math.inf
    ok = result.diverged_at is None and speed <= scenario.gamma_bar
    final = float(np.linalg.norm(result.e[-1])) if result.e.size else math.nan
    where = "" if result.diverged_at is None else f", diverged at t = {result.diverged_at:.4g} s"
    return ok, f"H = {step * 1e3:.5g} ms: max ‖q̇‖ = {speed:.4g}, final ‖q̃‖ = {final:.3g}{where}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="paper-suggested")
    ap.add_argument("--horizon", type=float, default=None)
    ap.add_argument("--lo", type=float, default=0.5e-3, help="a step that converges [s]")
    ap.add_argument("--hi", type=float, default=1e-3, help="a step that does not [s]")
    args = ap.parse_args()

    from vatc.fmu_build import build_fmus
    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification import verify_scenario
    from vatc.verification.sampled_certified import certify_sampling

    sc = load_scenario(args.scenario)
    if args.horizon is not None:
        sc = sc.replace(horizon=args.horizon)
    res = verify_scenario(sc, samples=2000, lyapunov=False, run=False)
    lam1, lam2 = res.conditions["lambda1"].lhs, res.conditions["lambda2"].lhs
    cert = certify_sampling(sc, model_of(sc.model), res.constants, lam1, lam2)
    sd = res.sampled_data.certified if res.sampled_data else None
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_fmus(sc, Path(tmp))
        n_ok = round(sc.horizon / args.lo)  # many steps: converges
        n_bad = round(sc.horizon / args.hi)  # few steps: does not
        start = time.perf_counter()
        for n in (n_ok, n_bad):
            ok, line = converges(sc, fmus, n)
            print(("converges  " if ok else "diverges   ") + line)
        while n_ok - n_bad > 1 and n_ok > n_bad * (1 + 1e-3):
            mid = (n_ok + n_bad) // 2
            ok, line = converges(sc, fmus, mid)
            print(("converges  " if ok else "diverges   ") + line)
            if ok:
                n_ok = mid
            else:
                n_bad = mid
        seconds = time.perf_counter() - start
    print()
    print(
        f"{sc.name}: co-simulation converges at H = {sc.horizon / n_ok * 1e3:.5g} ms, "
        f"not at H = {sc.horizon / n_bad * 1e3:.5g} ms ({seconds:.0f} s of runs)"
    )
    if sd is not None and sd.max_stable_step is not None:
        print(f"indicative linearised limit: {sd.max_stable_step * 1e3:.5g} ms")
    if cert.h_star is not None:
        ratio = sc.horizon / n_ok / cert.h_star
        print(f"certified h*: {cert.h_star * 1e3:.4g} ms ({ratio:.3g}× below the observed limit)")
    else:
        print(f"certified h*: none ({cert.note})")


if __name__ == "__main__":
    main()
