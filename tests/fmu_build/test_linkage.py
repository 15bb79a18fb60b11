"""Linkable, isolated FMU sources and binaries (issue 12, points 1 and 2).

Every non-FMI symbol is static or carries the FMU's prefix; with FMI2_FUNCTION_PREFIX the
fmi2 functions are prefixed, so both FMUs link into one C program; the binaries of vatc's
build, of the documented compiler line, of CMake and of `fmpy compile` export only the fmi2
functions; two plants with the same modelIdentifier loaded RTLD_GLOBAL stay independent;
no binary needs a glibc newer than 2.17."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import HARNESS
from test_harness_valgrind import _fmpy_loop, _loop_args

from vatc.fmu_build.builder import fmi_headers_dir

FMI2_COSIM = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}  # fmt: skip
needs_binutils = pytest.mark.skipif(
    shutil.which("nm") is None or shutil.which("objdump") is None, reason="binutils missing"
)


def _so(unzipped: Path) -> Path:
    return next((unzipped / "binaries").rglob("*.so"))


def _exported(so: Path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


def _rebuild(unzipped: Path, into: Path, how: str) -> Path:
    """A copy of the FMU with its binary rebuilt from sources/ as a user would."""
    copy = Path(shutil.copytree(unzipped, into))
    so = _so(copy)
    so.unlink()
    src = copy / "sources"
    if how == "compiler line":  # the line in sources/fmu.c, without -fvisibility=hidden
        subprocess.run(["cc", "-O2", "-shared", "-fPIC", f"-I{src}", str(src / "fmu.c"), "-o",
                        str(so), "-lm"], check=True, capture_output=True)  # fmt: skip
    elif how == "cmake":  # the CMakeLists.txt in sources/
        build = into.parent / f"{into.name}-build"
        for cmd in (["cmake", "-S", str(src), "-B", str(build)], ["cmake", "--build", str(build)]):
            subprocess.run(cmd, check=True, capture_output=True, timeout=120)
        shutil.copy(build / so.name, so)
    else:  # `fmpy compile`: CMake with fmpy's CMakeLists and our buildDescription.xml
        from fmpy.build import build_platform_binary

        build_platform_binary(unzipdir=str(copy), build_dir=None)
    assert so.is_file()
    return copy


@needs_binutils
@pytest.mark.parametrize("role", ["controller", "plant"])
def test_binaries_export_only_the_fmi_functions(paper_fmus, role):
    assert _exported(_so(getattr(paper_fmus, f"{role}_dir"))) == FMI2_COSIM | {
        "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
        "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
        "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
        "fmi2GetNominalsOfContinuousStates",
    }  # fmt: skip


@needs_binutils
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
@pytest.mark.parametrize("how", ["compiler line", "cmake", "fmpy compile"])
def test_rebuilt_binaries_export_only_the_fmi_functions(paper_fmus, tmp_path, how):
    copy = _rebuild(paper_fmus.plant_dir, tmp_path / "plant", how)
    exported = _exported(_so(copy))
    assert exported and all(name.startswith("fmi2") for name in exported), exported


@needs_binutils
@pytest.mark.parametrize("role", ["controller", "plant"])
def test_glibc_baseline_2_17(paper_fmus, role):
    """The highest GLIBC symbol version a binary needs is at most 2.17 (exp, log and pow are
    bound to their original versions: glibc 2.29 added new ones)."""
    out = subprocess.run(["objdump", "-T", str(_so(getattr(paper_fmus, f"{role}_dir")))],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([\d.]+)", out)}
    assert versions, out[:500]
    assert max(versions) <= (2, 17), sorted(versions)
    if role == "controller":  # the controller calls exp and pow: they are there, old versions
        assert re.search(r"\bexp\b", out) and re.search(r"\bpow\b", out)


def _compile_object(unzipped: Path, prefix: str, out: Path) -> Path:
    src = unzipped / "sources"
    cmd = ["cc", "-O2", "-c", "-fPIC", f"-DFMI2_FUNCTION_PREFIX={prefix}", f"-I{src}",
           str(src / "fmu.c"), "-o", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    return out


@needs_binutils
def test_both_sources_link_into_one_program(paper_fmus, tmp_path):
    """Controller and plant sources, compiled with their FMI2_FUNCTION_PREFIX, link into one
    C program (no dlopen) whose closed loop equals the loop over the binaries bit for bit."""
    built = paper_fmus
    prefixes = {}
    objects = []
    for role in ("controller", "plant"):
        unzipped = getattr(built, f"{role}_dir")
        ident = json.loads((unzipped / "resources" / "vatc_build.json").read_text())
        prefixes[role] = f"{built.scenario.name}_{ident['fmu']}_"
        obj = _compile_object(unzipped, prefixes[role], tmp_path / f"{role}.o")
        objects.append(obj)
        defined = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                                 text=True, check=True).stdout.split()[2::3]  # fmt: skip
        model_identifier = _so(unzipped).stem
        for name in defined:  # every global symbol carries a per-FMU prefix
            assert name.startswith((prefixes[role] + "fmi2", model_identifier + "_casadi_")), name
    exe = tmp_path / "static_loop"
    subprocess.run(
        ["cc", "-O2", "-DHARNESS_STATIC", f"-DCTRL_PREFIX={prefixes['controller']}",
         f"-DPLANT_PREFIX={prefixes['plant']}", f"-I{built.controller_dir / 'sources'}",
         f"-I{fmi_headers_dir()}",
         str(HARNESS), *map(str, objects), "-o", str(exe), "-ldl", "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    args = _loop_args(built, 400)
    args[1] = args[3] = "-"  # no binaries: the FMUs are linked in
    static = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=60)
    assert static.returncode == 0, static.stderr
    result = json.loads(static.stdout)
    q, theta = _fmpy_loop(built, 400)
    assert result["q"] == q and result["theta_hat"] == theta


_TWO_PLANTS = r"""
import ctypes, json, os, sys
sys.path.insert(0, sys.argv[1])
from fmu_build_driver import Slave
dirs = sys.argv[2:]
for d in dirs:  # as a tool that loads every FMU library with RTLD_GLOBAL
    so = next(p for p in __import__("pathlib").Path(d, "binaries").rglob("*.so"))
    ctypes.CDLL(str(so), mode=os.RTLD_GLOBAL)
slaves = [Slave(__import__("pathlib").Path(d), instance_name=f"p{k}") for k, d in
          enumerate(dirs)]
out = []
for s in slaves:
    s.init()
    for k in range(200):
        assert s.step(k * 1e-3, 1e-3) == 0
    out.append(s.get_array("q", 2))
print(json.dumps(out))
"""


def _plants_in_one_process(*dirs: Path) -> list:
    proc = subprocess.run(
        [sys.executable, "-c", _TWO_PLANTS, str(Path(__file__).parent), *map(str, dirs)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_two_plants_loaded_rtld_global_stay_independent(paper_fmus, literal_fmus, tmp_path):
    """paper (hanging arm) and paper-literal (upright arm) plants with the same
    modelIdentifier, both rebuilt by the documented compiler line and loaded RTLD_GLOBAL into
    one process: each runs its own equations (the same as when loaded alone)."""
    a = _rebuild(paper_fmus.plant_dir, tmp_path / "a", "compiler line")
    b = _rebuild(literal_fmus.plant_dir, tmp_path / "b", "compiler line")
    assert _so(a).name == _so(b).name  # the same modelIdentifier: only linkage separates them
    alone_a, alone_b = _plants_in_one_process(a)[0], _plants_in_one_process(b)[0]
    together = _plants_in_one_process(a, b)
    assert together == [alone_a, alone_b]
    assert alone_a != alone_b  # gravity at 0° and 180°: different trajectories
