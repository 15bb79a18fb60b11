"""CPU per box of the trig-polynomial expansion and of verified PD, against a base commit.

    python benchmarks/bench_trig_box.py [--base ae5312c] [--rounds 2] [--repeats 3]

Per box (CPU seconds, ``time.process_time``; the least over the repeats in a process and
over the rounds):

- *the expansion alone*, ``TrigArray.expand_entries`` of the UR5's c2, c1, αM and M and the
  Panda's M on boxes of radius 0.05, in the batches the searches use;
- *trig q-box*, UR5 c2, c1 and αM: ``trig_tensor._Enclosure`` (expansion, corners, flattenings)
  on the first ``--boxes`` boxes (default: one of the enclosure's own chunks, 14, 68, 89) of
  ``certify_tensor``'s starting grid (radius π/3) and on boxes of radius 0.05 at random
  points;
- *verified PD*, UR5 and Panda λm: ``TrigMass.expand`` and ``box_test`` on a batch of 32 of
  ``certify_eigenvalue``'s starting boxes (radius π/4) and on 32 boxes of radius 0.05 within
  0.3 of the minimiser ``_seed`` finds, at the target (1 − 0.02)·λm; and
  ``certify_eigenvalue`` itself (λm, rtol 0.02) stopped at 15 000 boxes (Panda: 2 000),
  once per process (the same boxes for both: the verdicts are the same).

The base is ``trig_polynomial.py`` and ``verified_pd.py`` at ``--base`` (``git show`` into a
temporary directory, imported as modules of their own: the old verified PD sees the old
expansion); everything else is the working tree's. Each implementation runs in a process of
its own (BLAS threads one implementation leaves spinning would be counted against the
other), base and new alternating, on the same polynomials (built once, pickled). The ratio
is base / new. The arms need the ``robots`` extra.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FILES = ("trig_polynomial", "verified_pd")


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def base_modules(commit: str, tmp: Path) -> dict[str, ModuleType]:
    """trig_polynomial and verified_pd at ``commit``, the latter bound to the former."""
    for f in FILES:
        text = subprocess.run(
            ["git", "show", f"{commit}:src/vatc/verification/{f}.py"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        (tmp / f"{f}.py").write_text(text)
    key = "vatc.verification.trig_polynomial"
    current = sys.modules[key]
    tp = _load("base_trig_polynomial", tmp / "trig_polynomial.py")
    sys.modules[key] = tp  # the old verified_pd imports the old expansion
    try:
        vp = _load("base_verified_pd", tmp / "verified_pd.py")
    finally:
        sys.modules[key] = current
    return {"trig_polynomial": tp, "verified_pd": vp}


def as_base(obj, tp: ModuleType):
    """The same polynomial (coefficients, errors) as an object of the base classes."""
    if hasattr(obj, "_full"):  # a TrigMass: its matrix layout too
        out = tp.TrigMass.__new__(tp.TrigMass)
        out.rows, out.cols, out._full = obj.rows, obj.cols, obj._full
    else:
        out = tp.TrigArray.__new__(tp.TrigArray)
    tp.TrigArray.__init__(out, obj.n, obj.active, obj.degrees, obj.coef, obj.coef_err)
    return out


def pd_step(trig, module: ModuleType, lo: np.ndarray, hi: np.ndarray, target: float) -> None:
    """One batch of verified PD: the expansion and the box test."""
    terms, e, arcs = trig.expand(lo, hi)
    module.box_test(terms, e, arcs, 1.0, target)


def least_cpu(f: Callable[[], object], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        f()
        best = min(best, time.process_time() - t0)
    return best


def worker(impl: str, arm: str, data: Path, base: str, boxes: int, repeats: int) -> None:
    """Measure every case of ``arm`` with one implementation; print {case: s per box}."""
    from vatc.verification import trig_tensor as tt
    from vatc.verification import verified_pd as vp

    tensors, trig = pickle.loads(data.read_bytes())
    pd_module: ModuleType = vp
    if impl == "base":
        with tempfile.TemporaryDirectory() as tmp:
            mods = base_modules(base, Path(tmp))
        tensors = {
            k: tt.TrigTensor(t.name, as_base(t.array, mods["trig_polynomial"]), t.shape)
            for k, t in tensors.items()
        }
        trig, pd_module = as_base(trig, mods["trig_polynomial"]), mods["verified_pd"]
    rng = np.random.default_rng(0)
    out: dict[str, float] = {}
    for name, arr in [(k, t.array) for k, t in tensors.items()] + [("M", trig)]:
        # the expansion alone, in the enclosure's batches (verified PD's: 32)
        b = 32 if name == "M" else max(1, (1 << 21) // (3**arr.d * arr.distinct.size))
        centres = rng.uniform(-math.pi, math.pi, (arr.d, b))
        f = partial(arr.expand_entries, centres - 0.05, centres + 0.05, distinct=True)
        out[f"{arm} expand_entries {name}|r=0.05, {b} a batch"] = least_cpu(f, repeats) / b
    for name, t in tensors.items():
        d = t.array.d
        starts = (-math.pi, -math.pi / 3, math.pi / 3)
        enc = tt._Enclosure(t)
        nb = boxes or enc.chunk  # by default one of the enclosure's own chunks
        grid = np.array(list(itertools.product(starts, repeat=d))).T[:, :nb]
        centres = rng.uniform(-math.pi, math.pi, (d, nb))
        for label, lo, hi in (
            ("grid r=π/3", grid, grid + 2 * math.pi / 3),
            ("r=0.05", centres - 0.05, centres + 0.05),
        ):
            cpu = least_cpu(partial(enc, lo, hi), repeats)
            out[f"{arm} trig q-box {name}|{label}"] = cpu / lo.shape[1]
    d = trig.d
    best, where = vp._seed(trig, 1.0)  # the working tree's seed: the same target for both
    target = best - 0.02 * abs(best)
    starts = (-math.pi, -0.5 * math.pi, 0.0, 0.5 * math.pi)
    grid = np.array(list(itertools.product(starts, repeat=d))).T[:, :32]
    near = where[trig.active, None] + rng.uniform(-0.3, 0.3, (d, 32))
    for label, lo, hi in (
        ("grid r=π/4", grid, grid + 0.5 * math.pi),
        ("r=0.05 near argmin", near - 0.05, near + 0.05),
    ):
        cpu = least_cpu(partial(pd_step, trig, pd_module, lo, hi, target), repeats)
        out[f"{arm} verified PD λm|{label}"] = cpu / lo.shape[1]
    # the search itself (its seed included), stopped at a budget: the same boxes for both
    budget = 15_000 if arm == "ur5" else 2_000
    run = partial(pd_module.certify_eigenvalue, trig, "lower", rtol=0.02, budget=budget)
    t0 = time.process_time()
    res = run()
    out[f"{arm} verified PD λm|search, {res.boxes} boxes"] = (time.process_time() - t0) / res.boxes
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="ae5312c")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--boxes", type=int, default=0, help="trig q-box boxes a batch (0: the enclosure's chunk)"
    )
    ap.add_argument("--worker", nargs=3, metavar=("IMPL", "ARM", "DATA"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        impl, arm, data = args.worker
        worker(impl, arm, Path(data), args.base, args.boxes, args.repeats)
        return

    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification import constants

    print(f"load average at start: {os.getloadavg()[0]:.2f}; base {args.base}")
    best: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for arm in ("ur5", "panda"):
            model = model_of(load_scenario(arm).model)
            tensors = constants.trig_tensors(model) if arm == "ur5" else {}
            chosen = {k: tensors[k] for k in ("c2", "c1", "alpha_M") if k in tensors}
            files[arm] = Path(tmp) / f"{arm}.pkl"
            files[arm].write_bytes(pickle.dumps((chosen, constants.mass_polynomial(model))))
        for _ in range(args.rounds):
            for arm, data in files.items():
                for impl in ("base", "new"):
                    cmd = [sys.executable, __file__, "--worker", impl, arm, str(data)]
                    cmd += ["--base", args.base, "--boxes", str(args.boxes)]
                    cmd += ["--repeats", str(args.repeats)]
                    run = subprocess.run(cmd, check=True, capture_output=True, text=True)
                    for case, cpu in json.loads(run.stdout.splitlines()[-1]).items():
                        mine = best.setdefault(case, {})
                        mine[impl] = min(mine.get(impl, math.inf), cpu)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    print(f"| {'what':<26} | {'boxes':<22} | new ms/box | base ms/box | base/new |")
    print(f"|{'-' * 28}|{'-' * 24}|-----------:|------------:|---------:|")
    for case, got in best.items():
        what, label = case.split("|")
        new, old = got["new"], got["base"]
        cost = f"{1e3 * new:10.2f} | {1e3 * old:11.2f} | {old / new:8.2f}"
        print(f"| {what:<26} | {label:<22} | {cost} |")


if __name__ == "__main__":
    main()
