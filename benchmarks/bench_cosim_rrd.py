"""``vatc cosim SCENARIO --rrd FILE`` with a cold constants cache against ``vatc cosim
SCENARIO``, measured in the same run.

    python benchmarks/bench_cosim_rrd.py [--scenario panda] [--repeats 3]

Each repeat runs, one after the other (so that both see the same load of a shared machine):

- **plain**: ``vatc cosim SCENARIO -q``, a whole process;
- **rrd, cold**: ``vatc cosim SCENARIO --rrd FILE --progress`` with a constants cache that
  holds nothing (``$VATC_CACHE_DIR`` a fresh folder whose ``fmus`` is the warm FMU cache:
  the FMUs are not rebuilt, no certified constant is found), the disk cache on;
- **recording**: the recording's own cost, in one fresh process: ``record_runs`` of the
  scenario without a sink (twice: the first loads what both need) and then with ``--rrd``;
  the difference is rerun's import, the blueprint, the sends and the file's write.

Reported: the wall time and the CPU (the process and its children) of each, the stage line
that says which W the traces hold, and the target of issue 19: the ``--rrd`` run within
2 × plain + the recording's own time, i.e. (rrd − recording) / plain ≤ 2. The least time of
each over the repeats is compared.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RECORDING = """
import sys, tempfile, time
from pathlib import Path
from vatc.cosim.runs import record_runs
from vatc.scenarios import load_scenario
scenario = load_scenario(sys.argv[1])
times = []
for rrd in (None, None, Path(tempfile.mkdtemp()) / "run.rrd"):
    start = time.perf_counter()
    record_runs([("", scenario)], rrd=rrd)
    times.append(time.perf_counter() - start)
print(times[2] - times[1], times[1])
"""


def timed(args: list[str], env: dict[str, str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall, CPU of the process and its children, the process) of ``args``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, cpu, proc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="panda")
    parser.add_argument("--repeats", type=int, default=3)
    opts = parser.parse_args()
    vatc = [sys.executable, "-m", "vatc", "cosim", opts.scenario]
    env = {k: v for k, v in os.environ.items() if k != "VATC_CONSTANTS_CACHE"}
    timed([*vatc, "-q"], env)  # the FMU cache warm (built on the first use)
    from vatc.outputs import cache_root

    fmus = cache_root()[0] / "fmus"
    rows: dict[str, list[tuple[float, float]]] = {"plain": [], "rrd, cold": [], "recording": []}
    note = ""
    for _ in range(opts.repeats):
        wall, cpu, _ = timed([*vatc, "-q"], env)
        rows["plain"].append((wall, cpu))
        cold = Path(tempfile.mkdtemp(prefix="vatc-cold-"))
        try:
            (cold / "fmus").symlink_to(fmus, target_is_directory=True)
            rrd = ["--rrd", str(cold / "run.rrd"), "--progress"]
            wall, cpu, proc = timed([*vatc, *rrd], {**env, "VATC_CACHE_DIR": str(cold)})
            assert not (cold / "constants").exists() or not any((cold / "constants").iterdir())
            note = next(line for line in proc.stderr.splitlines() if "bound W" in line)
        finally:
            shutil.rmtree(cold)
        rows["rrd, cold"].append((wall, cpu))
        wall, cpu, proc = timed([sys.executable, "-c", RECORDING, opts.scenario], env)
        rows["recording"].append((float(proc.stdout.split()[0]), cpu))
    print(note)  # the stage line: which W the traces hold
    print("| run | wall [s] | CPU [s] |\n|---|---:|---:|")
    for label, results in rows.items():
        for wall, cpu in results:
            shown = f"{cpu:.2f}" if label != "recording" else "–"
            print(f"| {label} | {wall:.2f} | {shown} |")
    plain, rrd, own = (min(w for w, _ in rows[k]) for k in rows)
    print(
        f"rrd / plain: {rrd / plain:.2f}; (rrd − recording {own:.2f} s) / plain: "
        f"{(rrd - own) / plain:.2f} (target ≤ 2)"
    )


if __name__ == "__main__":
    main()
