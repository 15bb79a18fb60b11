"""Compile time of the FMUs' generated C against its size: planar chains of N point masses.

For each N, ``vatc fmu build`` (FMI 2.0) writes the FMUs; each FMU's own ``sources/`` is then
compiled again at -O0, -O1 and -O2 with the builder's other flags, one compile at a time, and
the CPU time (user + system of the compiler), the wall time and the compiler's peak memory
are printed with the size of ``casadi_functions.c``. A compile over ``--timeout`` s is
stopped and shown as "> T". The builder's own choice (``vatc.fmu_build.builder.optimization``)
is printed beside each size: docs/benchmarks.md, docs/fmu.md.

    python benchmarks/bench_compile.py                     # N = 10, 20, 30, 50
    python benchmarks/bench_compile.py --links 10 20 --levels 1 2      # -O1 and -O2
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from pathlib import Path

from vatc.fmu_build.builder import CFLAGS, compiler, optimization


def chain_toml(n: int) -> str:
    """A planar chain of n point masses at the tips of links of 5/n m, hanging, m_n unknown."""
    links = "\n".join(f"    {{ m = {1.0 + 0.01 * i:.2f}, l = {5.0 / n:.4f}, "
                      f'shape = "point_mass_at_tip" }},' for i in range(n))  # fmt: skip
    zeros = ", ".join("0.0" for _ in range(n))
    return f"""description = "planar {n}-link chain of point masses (compile-time benchmark)"
horizon = 1.0
step = 0.001
gamma_bar = 3.0

[model]
name = "chain-{n}"
angles = "absolute"
gravity = 9.81
gravity_direction = "hanging"
unknown = ["m{n}"]
links = [
{links}
]

[trajectory]
kind = "sine_cosine"
amplitude = 0.1
omega = 1.0

[gains]
kp = 60.0
kv = 40.0
alpha = 4.0
gamma = [1.0]

[initial]
q = [{zeros}]
dq = [{zeros}]
theta_hat = [1.0]

[lambda_schedule]
kind = "exponential"
a = 5.0
b = 1.0
"""


def timed_compile(sources: Path, level: str, timeout: float) -> tuple[float, float, float] | None:
    """(CPU s, wall s, peak MB) of one compile of sources/fmu.c, None past ``timeout``."""
    out = sources.parent / f"x{level}.so"
    cmd = [*compiler(), level, *CFLAGS, f"-I{sources}", str(sources / "fmu.c"), "-o", str(out),
           "-lm"]  # fmt: skip
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    timer = threading.Timer(timeout, proc.kill)
    timer.start()
    try:
        _, status, usage = os.wait4(proc.pid, 0)  # this compile's own resource usage
    finally:
        timer.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode < 0:  # killed at the timeout
        return None
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}")
    wall = time.perf_counter() - start
    return usage.ru_utime + usage.ru_stime, wall, usage.ru_maxrss / 1024  # kB on Linux


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="+", default=[10, 20, 30, 50])
    parser.add_argument("--levels", nargs="+", default=["0", "1", "2"], help="-O levels")
    parser.add_argument("--timeout", type=float, default=1200.0, help="s per compile [1200]")
    args = parser.parse_args(argv)
    args.levels = [f"-O{level}" for level in args.levels]
    print("| N | FMU | generated C | builder | " + " | ".join(
        f"{lv} CPU (wall, peak)" for lv in args.levels) + " |")  # fmt: skip
    print("|---:|---|---:|---|" + "---:|" * len(args.levels))
    with tempfile.TemporaryDirectory(prefix="vatc-bench-compile-") as tmp:
        for n in args.links:
            folder = Path(tmp) / f"chain{n}"
            folder.mkdir()
            toml = folder / f"chain{n}.toml"
            toml.write_text(chain_toml(n), encoding="utf-8")
            vatc = [sys.executable, "-m", "vatc"]
            subprocess.run([*vatc, "fmu", "build", str(toml), "--out", str(folder), "--fmi",
                            "2", "-q"], check=True, stdout=subprocess.DEVNULL)  # fmt: skip
            for role in ("controller", "plant"):
                unpacked = folder / role
                with zipfile.ZipFile(folder / f"{role}.fmu") as zf:
                    zf.extractall(unpacked)
                sources = unpacked / "sources"
                size = (sources / "casadi_functions.c").stat().st_size
                cells = []
                for level in args.levels:
                    got = timed_compile(sources, level, args.timeout)
                    if got is None:
                        cells.append(f"> {args.timeout:g} s")
                    else:
                        cells.append(f"{got[0]:.1f} s ({got[1]:.1f} s, {got[2]:.0f} MB)")
                print(f"| {n} | {role} | {size / 1e6:.2f} MB | {optimization(size)} | "
                      + " | ".join(cells) + " |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
