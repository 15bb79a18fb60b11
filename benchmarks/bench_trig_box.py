"""CPU per box of the trig-polynomial expansion and of verified PD, against a reference commit.

    python benchmarks/bench_trig_box.py [--base ae5312c] [--repeats 3]

Per box (CPU seconds of this process, ``time.process_time``; the minimum over the repeats,
the old and the new implementation interleaved so that both see the same load):

- *trig q-box*, UR5 c2 and αM: ``trig_tensor._Enclosure`` (expansion, corners, flattenings)
  on the first boxes of ``certify_tensor``'s starting grid (radius π/3) and on boxes of radius
  0.05 at random points;
- *verified PD*, UR5 and Panda λm: ``TrigMass.expand`` and ``box_test`` on a batch of 32 of
  ``certify_eigenvalue``'s starting boxes (radius π/4) and on 32 boxes of radius 0.05 about
  the attained minimiser, at the target (1 − 0.02)·λm found by ``_seed``.

The reference is the working tree's ``trig_polynomial.py`` and ``verified_pd.py`` at
``--base`` (``git show`` into a temporary directory, imported as modules of their own: the
old verified PD sees the old expansion); everything else is the working tree's. The ratio
is base / new, measured in the same run. The arms need the ``robots`` extra.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import math
import os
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


def best_of(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """The least CPU time of each function over ``repeats`` interleaved rounds."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeats):
        for name, f in fns.items():
            t0 = time.process_time()
            f()
            best[name] = min(best[name], time.process_time() - t0)
    return best


def pd_step(trig, module: ModuleType, lo: np.ndarray, hi: np.ndarray, target: float) -> None:
    """One batch of verified PD: the expansion and the box test."""
    terms, e, arcs = trig.expand(lo, hi)
    module.box_test(terms, e, arcs, 1.0, target)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="ae5312c")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--boxes", type=int, default=28, help="trig q-box boxes per batch")
    args = ap.parse_args()

    from vatc.model import model_of
    from vatc.scenarios import load_scenario
    from vatc.verification import constants
    from vatc.verification import trig_tensor as tt
    from vatc.verification import verified_pd as vp

    print(f"load average at start: {os.getloadavg()[0]:.2f}; base {args.base}")
    rows: list[tuple[str, str, float, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = base_modules(args.base, Path(tmp))
        rng = np.random.default_rng(0)
        for arm in ("ur5", "panda"):
            model = model_of(load_scenario(arm).model)
            if arm == "ur5":
                tensors = constants.trig_tensors(model)
                for name in ("c2", "alpha_M"):
                    t = tensors[name]
                    d = t.array.d
                    old = tt.TrigTensor(t.name, as_base(t.array, base["trig_polynomial"]), t.shape)
                    starts = (-math.pi, -math.pi / 3, math.pi / 3)
                    grid = np.array(list(itertools.product(starts, repeat=d))).T[:, : args.boxes]
                    centres = rng.uniform(-math.pi, math.pi, (d, args.boxes))
                    for label, lo, hi in (
                        ("grid r=π/3", grid, grid + 2 * math.pi / 3),
                        ("r=0.05", centres - 0.05, centres + 0.05),
                    ):
                        new_enc, old_enc = tt._Enclosure(t), tt._Enclosure(old)
                        got = best_of(
                            {"new": partial(new_enc, lo, hi), "base": partial(old_enc, lo, hi)},
                            args.repeats,
                        )
                        b = lo.shape[1]
                        rows.append(
                            (f"{arm} trig q-box {name}", label, got["new"] / b, got["base"] / b)
                        )
            trig = constants.mass_polynomial(model)
            assert trig is not None
            old_trig = as_base(trig, base["trig_polynomial"])
            d = trig.d
            best, where = vp._seed(trig, 1.0)
            target = best - 0.02 * abs(best)
            starts = (-math.pi, -0.5 * math.pi, 0.0, 0.5 * math.pi)
            grid = np.array(list(itertools.product(starts, repeat=d))).T[:, :32]
            near = where[trig.active, None] + rng.uniform(-0.3, 0.3, (d, 32))
            for label, lo, hi in (
                ("grid r=π/4", grid, grid + 0.5 * math.pi),
                ("r=0.05 near argmin", near - 0.05, near + 0.05),
            ):
                new = partial(pd_step, trig, vp, lo, hi, target)
                old_step = partial(pd_step, old_trig, base["verified_pd"], lo, hi, target)
                got = best_of({"new": new, "base": old_step}, args.repeats)
                b = lo.shape[1]
                rows.append((f"{arm} verified PD λm", label, got["new"] / b, got["base"] / b))
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    print(f"| {'what':<26} | {'boxes':<20} | new ms/box | base ms/box | base/new |")
    print(f"|{'-' * 28}|{'-' * 22}|-----------:|------------:|---------:|")
    for what, label, new, old in rows:
        cost = f"{1e3 * new:10.2f} | {1e3 * old:11.2f} | {old / new:8.2f}"
        print(f"| {what:<26} | {label:<20} | {cost} |")


if __name__ == "__main__":
    main()
