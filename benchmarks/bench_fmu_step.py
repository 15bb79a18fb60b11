"""Per-step cost of the native controller FMU vs a pythonfmu build of the same control law.

One communication step = fmi2SetReal of the 10 inputs (q, dq, q_ref, dq_ref, ddq_ref),
fmi2GetReal of the 8 outputs (tau, theta_hat, e, s, lambda), fmi2DoStep(h = 1 ms). Both FMUs
compute the same CasADi Functions (vatc.fmu_build.codegen: the native one as generated C,
the pythonfmu one, benchmarks/pythonfmu_controller.py, by evaluating them in Python), with
the same value references.

(a) through fmpy's low-level FMU2Slave calls with ctypes arrays allocated once;
(b) from the C master benchmarks/fmu_step_harness.c (dlopen + fmi2 calls), for both binaries:
    the pythonfmu binary is dlopened there too, with libpython loaded first (RTLD_GLOBAL) and
    the venv on PYTHONPATH; if that fails, the ratio uses the pythonfmu figure of (a).

    python benchmarks/bench_fmu_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from harness_wiring import block_size, first_references
from pythonfmu_controller import build_pythonfmu_controller

from vatc.fmu_build.builder import build_fmus_detailed, fmi_headers_dir
from vatc.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def io_references(unzipped: Path) -> tuple[int, int, int, int]:
    """(first input vr, inputs, first output vr, outputs) of the controller: the inputs
    q … ddq_ref and the outputs tau … lambda are consecutive (from its modelDescription)."""
    n, l = block_size(unzipped, "q"), block_size(unzipped, "theta_hat")
    first = first_references(unzipped, "q", "tau")
    return first["q"], 5 * n, first["tau"], 3 * n + l + 1


def _unzip(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


def fmpy_step_cost(unzipped: Path, steps: int, repeats: int = 3) -> tuple[float, list[float]]:
    """Best seconds per step through fmpy's low-level calls, and the last outputs."""
    md = read_model_description(str(unzipped))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bench",
    )
    first_in, N_IN, first_out, N_OUT = io_references(unzipped)
    vr_in = (ctypes.c_uint * N_IN)(*range(first_in, first_in + N_IN))
    vr_out = (ctypes.c_uint * N_OUT)(*range(first_out, first_out + N_OUT))
    u = (ctypes.c_double * N_IN)()
    y = (ctypes.c_double * N_OUT)()
    best = float("inf")
    for _ in range(repeats):
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        c, h, t = fmu.component, 1e-3, 0.0
        set_real, get_real, do_step = fmu.fmi2SetReal, fmu.fmi2GetReal, fmu.fmi2DoStep
        t0 = time.perf_counter()
        for i in range(steps):
            u[0] = u[1] = 0.1 * (i % 7)
            set_real(c, vr_in, N_IN, u)
            get_real(c, vr_out, N_OUT, y)
            do_step(c, t, h, 1)
            t = (i + 1) * h
        best = min(best, (time.perf_counter() - t0) / steps)
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)  # (fmpy's freeInstance also unloads the library)
    fmu.freeLibrary()
    return best, list(y)


def plant_io(unzipped: Path) -> tuple[int, int, int, int]:
    """(first input vr, inputs, first output vr, outputs) of the plant: tau in, q, dq out."""
    n = block_size(unzipped, "q")
    first = first_references(unzipped, "tau", "q")
    return first["tau"], n, first["q"], 2 * n


def harness_cost(
    exe: Path, unzipped: Path, steps: int, env: dict | None = None, refs: tuple | None = None
) -> float | None:
    """ns per step from the C master, or None if the binary cannot run there."""
    md = read_model_description(str(unzipped))
    ident = md.coSimulation.modelIdentifier
    so = unzipped / "binaries" / "linux64" / f"{ident}.so"
    refs = [str(x) for x in (refs or io_references(unzipped))]
    cmd = [str(exe), "bench", str(so), md.guid, *refs, str(steps),
           (unzipped / "resources").as_uri()]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    lines = [x for x in proc.stdout.splitlines() if x.startswith("{")]
    if proc.returncode != 0 and lines:
        # pythonfmu's embedded interpreter crashes in Py_FinalizeEx at process exit, after
        # the figure was printed: keep the figure, say so
        print(f"  note: {ident}: the harness exited with {proc.returncode} at process exit, "
              "after the measurement", file=sys.stderr)  # fmt: skip
        return json.loads(lines[-1])["ns_per_step"]
    if proc.returncode != 0:
        why = (proc.stderr.strip() or proc.stdout.strip())[-400:]
        print(f"  harness could not run {ident} (exit {proc.returncode}): {why}", file=sys.stderr)
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])["ns_per_step"]


def compile_harness(work: Path) -> Path:
    """The C master benchmarks/fmu_step_harness.c, compiled into ``work``."""
    exe = work / "fmu_step_harness"
    subprocess.run(
        ["cc", "-O2", f"-I{fmi_headers_dir()}", str(ROOT / "benchmarks/fmu_step_harness.c"),
         "-o", str(exe), "-ldl", "-lm"],
        check=True,
    )  # fmt: skip
    return exe


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps per run (native)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="vatc-bench-") as tmp:
        work = Path(tmp)
        built = build_fmus_detailed(load_scenario("paper"), work / "native")
        native = _unzip(built["controller"][0], work / "native_x")
        # the native FMU's default: the reference inputs
        py_fmu = build_pythonfmu_controller("paper", work / "py", builtin_reference=False)
        pyfmu = _unzip(py_fmu, work / "py_x")

        py_steps = max(args.steps // 20, 500)
        t_native, y_native = fmpy_step_cost(native, args.steps)
        t_py, y_py = fmpy_step_cost(pyfmu, py_steps)
        _, y_native = fmpy_step_cost(native, 300, repeats=1)  # same inputs, same 300 steps
        _, y_py = fmpy_step_cost(pyfmu, 300, repeats=1)
        agree = max(abs(a - b) / max(1.0, abs(b)) for a, b in zip(y_native, y_py, strict=True))

        exe = compile_harness(work)
        c_native = harness_cost(exe, native, args.steps * 10)
        plant = _unzip(built["plant"][0], work / "plant_x")
        c_plant = harness_cost(exe, plant, args.steps * 10, refs=plant_io(plant))
        libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
        env = dict(os.environ)
        env["HARNESS_PRELOAD"] = str(libpython)
        env["PYTHONHOME"] = sys.base_prefix
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        c_py = harness_cost(exe, pyfmu, py_steps, env)

    print("FMU step cost (set 10 inputs, get 8 outputs, doStep), controller, paper scenario")
    print(f"outputs of the two builds after 300 equal steps agree to {agree:.1e} (relative)")
    print(
        f"(a) fmpy low-level, preallocated ctypes: native {t_native * 1e6:.2f} µs/step, "
        f"pythonfmu {t_py * 1e6:.1f} µs/step, ratio {t_py / t_native:.1f}x (goal >= 2x)"
    )
    if c_py is not None:
        source = "pythonfmu binary dlopened by the same C harness"
        ref_ns = c_py
    else:
        source = "pythonfmu figure of (a) (its binary could not run from C)"
        ref_ns = t_py * 1e9
    print(f"(b) C harness: native {c_native:.0f} ns/step (goal <= 1000), "
          f"pythonfmu {ref_ns / 1e3:.1f} µs/step [{source}], ratio {ref_ns / c_native:.0f}x "
          "(goal >= 20x)")  # fmt: skip
    print(f"(c) C harness, plant FMU (set 2 torques, get q, dq, doStep of 1 ms = 4 RK4 steps "
          f"with a Cholesky solve of M each stage): {c_plant:.0f} ns/step")  # fmt: skip


if __name__ == "__main__":
    main()
