"""``build_fmus``: CasADi C code + the C FMI layer (templates/) -> controller.fmu, plant.fmu.

Each FMU is one translation unit (``sources/fmu.c`` includes the CasADi output, the model
file and the shared FMI layer), compiled with the platform C compiler (``$CC``, else ``cc``)
at the optimisation level the generated code's size allows (:func:`optimization`: ``-O2``
for every shipped scenario, ``-O1`` or ``-O0`` for large arms; ``buildDescription.xml``
names it). The FMI 2.0 headers are fmpy's (``headers.fmi2_header``: with the standard's
``FMI2_FUNCTION_PREFIX`` rules). What the FMU was built from is written to
``resources/vatc_build.json`` and into the XML's vendor annotation. Writes are atomic:
everything is built in a temporary folder and zipped to a temporary file, and both FMUs are
renamed into place only when both have compiled.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import subprocess
import time
import uuid
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import fmpy

from vatc.errors import VatcInputError, VatcOutputError
from vatc.fmu_build import codegen
from vatc.fmu_build.codegen import (
    ControllerFunctions,
    PlantFunctions,
    generate_c,
)
from vatc.fmu_build.config_header import config_header
from vatc.fmu_build.headers import (
    FMI2_HEADERS,
    FMI3_HEADERS,
    HeaderError,
    fmi_header,
    fmi_headers_dir,
)
from vatc.fmu_build.model_description import model_description_xml, model_description_xml3
from vatc.fmu_build.variables import (
    FmuSpec,
    IoLayout,
    controller_layout,
    controller_spec,
    plant_spec,
)
from vatc.model import model_of
from vatc.outputs import (
    commit,
    discard,
    output_dir,
    output_folder,
    temporary_beside,
    temporary_folder,
)
from vatc.scenarios import Scenario

__all__ = ["FmuBuildError", "FmuPaths", "build_fmus", "build_fmus_detailed", "fmi_headers_dir"]

#: The file in resources/ that says what the FMU was built from (as the XML annotation).
BUILD_INFO = "vatc_build.json"
SHARED_TEMPLATES = ("fmuCommon.c", "model.h", "fmu.c")
#: FMI version -> (its layer, its headers, the binaries/ folder, the .fmu file suffix)
FMI_LAYERS = {
    "2": ("fmi2Functions.c", FMI2_HEADERS, fmpy.platform, ""),
    "3": ("fmi3Functions.c", FMI3_HEADERS, fmpy.platform_tuple, "-fmi3"),
}
FMI_VERSIONS = tuple(FMI_LAYERS)
#: The compiler flags besides the optimisation level (:func:`optimization`).
CFLAGS = ("-shared", "-fPIC", "-fvisibility=hidden", "-std=c99")
#: (largest generated CasADi C in bytes, level): gcc's -O2 time grows faster than the code
#: on CasADi's long straight-line functions (planar point-mass chains, CPU s at -O2/-O1/-O0:
#: 20 links, 0.83 MB, 11/7/2; 30 links, 2.3 MB, 62/33/4; 50 links, 9.3 MB, 413/38/16;
#: docs/benchmarks.md). Every shipped scenario is below 0.11 MB: -O2, as always.
OPTIMIZATION = ((1_000_000, "-O2"), (10_000_000, "-O1"))
OPTIMIZATION_ABOVE = "-O0"  # linear in the code's size


def optimization(size: int) -> str:
    """The optimisation level for ``size`` bytes of generated CasADi C (:data:`OPTIMIZATION`)."""
    for limit, level in OPTIMIZATION:
        if size <= limit:
            return level
    return OPTIMIZATION_ABOVE


def optimization_reason(size: int) -> str:
    """Why :func:`optimization` chose its level, for the stage line of a large FMU."""
    level = optimization(size)
    limit = next((lim for lim, lv in OPTIMIZATION if lv == level), OPTIMIZATION[-1][0])
    side = "up to" if level != OPTIMIZATION_ABOVE else "above"
    return f"{level} ({side} {limit / 1e6:g} MB of generated C; -O2 would take minutes)"


class FmuBuildError(VatcInputError):
    """The C compiler is missing or failed; the message carries its output (exit 2)."""

    def __init__(self, message: str) -> None:
        self.message = message
        super().__init__("fmu build", message)

    def _message(self) -> str:
        return self.message


@dataclass(frozen=True)
class FmuPaths:
    """The two FMUs written by :func:`build_fmus`."""

    controller: Path
    plant: Path


@dataclass(frozen=True)
class BuiltFmu:
    """One FMU before it is moved into place: its GUID and temporary zip, the size of its
    generated CasADi C and the optimisation level it was compiled at."""

    guid: str
    archive: Path
    c_bytes: int = 0
    level: str = "-O2"


def _template(name: str) -> str:
    return resources.files("vatc.fmu_build").joinpath("templates").joinpath(name).read_text()


def compiler() -> list[str]:
    """The C compiler command: ``$CC`` if set, else ``cc``."""
    cc = os.environ.get("CC", "").strip() or "cc"
    return shlex.split(cc)


def _guid(*parts: str) -> str:
    """A GUID that changes whenever the model description or any source changes."""
    digest = hashlib.sha256("\0".join(parts).encode()).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=4)) + "}"


def _model_description(spec: FmuSpec, guid: str, fmi: str) -> str:
    if fmi == "3":
        return model_description_xml3(spec, guid)
    return model_description_xml(spec, guid, ["fmu.c"])


def _sources(
    spec: FmuSpec, model_file: str, casadi_c: str, sizes: dict, functions: dict, fmi: str
) -> tuple[str, dict]:
    """(GUID, {file name in sources/: text}) of one FMU. ``functions``: see config_header;
    buildDescription.xml names the optimisation level (:func:`optimization`)."""
    layer, headers, _, _ = FMI_LAYERS[fmi]
    files = {name: _template(name) for name in (*SHARED_TEMPLATES, layer)}
    files["model.c"] = _template(model_file)
    files["casadi_functions.c"] = casadi_c
    ident = spec.model_identifier
    for name in ("CMakeLists.txt", "buildDescription.xml"):
        files[name] = (
            _template(name)
            .replace("@MODEL_IDENTIFIER@", ident)
            .replace("@OPTIMIZATION@", optimization(len(casadi_c.encode())))
        )
    try:
        for name in headers:
            files[name] = fmi_header(name)
    except (OSError, HeaderError) as err:
        raise FmuBuildError(f"FMI {fmi} headers: {err}") from None
    unsigned = _model_description(spec, "{GUID}", fmi) + config_header(
        spec, "{GUID}", sizes, functions, int(fmi)
    )
    guid = _guid(unsigned, *(files[k] for k in sorted(files)))
    files["config.h"] = config_header(spec, guid, sizes, functions, int(fmi))
    return guid, files


def _compile(source: Path, target: Path, include: Path, level: str = "-O2") -> None:
    cmd = [*compiler(), level, *CFLAGS, f"-I{include}", str(source), "-o", str(target), "-lm"]
    try:
        # the compiler's own temporary files go into the build's work folder (include is
        # <work>/<model>/sources): a compiler killed by a signal leaves nothing in TMPDIR
        env = {**os.environ, "TMPDIR": str(include.parent.parent)}
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    except FileNotFoundError:
        raise FmuBuildError(
            f"C compiler {cmd[0]!r} not found: install gcc (or clang) or set $CC"
        ) from None
    except subprocess.TimeoutExpired:
        raise FmuBuildError(f"{shlex.join(cmd)} did not finish in 600 s") from None
    if proc.returncode != 0:
        output = (proc.stderr + proc.stdout).strip()
        raise FmuBuildError(
            f"compiling {source.name} failed (exit {proc.returncode}): {shlex.join(cmd)}\n" + output
        )


def _scratch_size(spec: FmuSpec) -> int:
    """Doubles of the model files' work arrays: the plant's RK4 stages and M, the controller's
    three θ̂ vectors (templates/plant.c and controller.c say what they take)."""
    n = sum(1 for v in spec.variables if v.block == "q")
    l = sum(1 for v in spec.variables if v.block == "theta_hat")
    return max(6 * 2 * n + n * n, 3 * l, 1)


def _build_one(
    spec: FmuSpec,
    model_file: str,
    functions: dict[str, tuple[ca.Function, list[str], list[str]]],
    work: Path,
    out_dir: Path,
    fmi: str = "2",
    announce: Callable[[str], None] | None = None,
) -> BuiltFmu:
    """Generate, compile and zip one FMU; ``announce`` gets a line before a compile at a
    level below -O2 (a large arm: which level, and why)."""
    casadi_c, sizes = generate_c([f for f, _, _ in functions.values()])
    c_bytes = len(casadi_c.encode())
    level = optimization(c_bytes)
    if announce is not None and level != OPTIMIZATION[0][1]:
        announce(
            f"{c_bytes / 1e6:.1f} MB of generated C: compiling at {optimization_reason(c_bytes)}"
        )
    sizes["SZ_SCRATCH"] = _scratch_size(spec)
    names = {prefix: (ins, outs) for prefix, (_, ins, outs) in functions.items()}
    guid, files = _sources(spec, model_file, casadi_c, sizes, names, fmi)
    root = work / f"{spec.model_identifier}-fmi{fmi}"
    (root / "sources").mkdir(parents=True)
    for name, text in files.items():
        (root / "sources" / name).write_text(text)
    (root / "modelDescription.xml").write_text(_model_description(spec, guid, fmi))
    (root / "resources").mkdir()
    (root / "resources" / BUILD_INFO).write_text(
        json.dumps({**spec.built_from, "guid": guid}, indent=2, sort_keys=True) + "\n"
    )
    binary_dir = root / "binaries" / FMI_LAYERS[fmi][2]
    binary_dir.mkdir(parents=True)
    _compile(
        root / "sources" / "fmu.c",
        binary_dir / (spec.model_identifier + fmpy.sharedLibraryExtension),
        root / "sources",
        level,
    )
    tmp = temporary_beside(out_dir / f"{spec.model_identifier}.fmu", ".fmu.tmp", option="--out")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
    except OSError as err:  # a full disk: one line, no archive left
        discard(tmp)
        raise VatcOutputError("--out", out_dir, err.strerror or type(err).__name__) from None
    except BaseException:
        discard(tmp)
        raise
    return BuiltFmu(guid=guid, archive=Path(tmp), c_bytes=c_bytes, level=level)


def fmu_specs(
    scenario: Scenario,
    ctrl: ControllerFunctions | None = None,
    model_identifier: str | None = None,
) -> tuple[FmuSpec, FmuSpec]:
    """The (controller, plant) variable lists of ``scenario`` (what the XML declares).

    ``ctrl``: the controller's Functions, if already built (their Jacobians give the
    feedthrough); ``model_identifier``: the base of both identifiers (default from the
    scenario's name).
    """
    if ctrl is None:
        ctrl = ControllerFunctions(model_of(scenario.model))
    return (
        controller_spec(
            scenario, _feedthrough(ctrl, controller_layout(scenario.model)), model_identifier
        ),
        plant_spec(scenario, model_identifier=model_identifier),
    )


def _feedthrough(ctrl: ControllerFunctions, layout: IoLayout) -> dict[str, list[str]]:
    """Output element -> input elements it depends on at the same instant (from CasADi);
    the outputs that no CasADi output gives (the state theta_hat) depend on none."""
    deps: dict[str, list[str]] = {name: [] for name in layout.outputs.names}
    for block in ctrl.outputs.name_out():
        rows = ctrl.elementwise_dependencies(block)
        for name, row in zip(layout.elements[block], rows, strict=True):
            deps[name] = [f"{b}[{i + 1}]" for b, i in row]
    return deps


def _prefixed(progress: Callable[[str], None], stage: str) -> Callable[[str], None]:
    return lambda line: progress(f"{stage}: {line}")


def build_fmus(
    scenario: Scenario, out_dir: str | os.PathLike, model_identifier: str | None = None
) -> FmuPaths:  # the FMI 2.0 pair
    """Write ``controller.fmu`` and ``plant.fmu`` for ``scenario`` into ``out_dir``.

    Raises :class:`FmuBuildError` (a :class:`VatcInputError`: one message, exit 2 in the
    CLI) when the compiler is missing or fails; then no .fmu is written or changed.
    """
    built = build_fmus_detailed(scenario, out_dir, model_identifier)
    return FmuPaths(controller=built["controller"][0], plant=built["plant"][0])


def build_fmus_detailed(
    scenario: Scenario,
    out_dir: str | os.PathLike,
    model_identifier: str | None = None,
    fmi_versions: tuple[str, ...] = ("2",),
    progress: Callable[[str], None] | None = None,
) -> dict[str, tuple[Path, str]]:
    """Like :func:`build_fmus`; returns {"controller": (path, GUID), "plant": (path, GUID)}
    for FMI 2.0 and {"controller-fmi3": ..., "plant-fmi3": ...} for FMI 3.0 (``fmi_versions``
    "2", "3" or both): written as ``controller.fmu``, ``plant.fmu``, ``controller-fmi3.fmu``,
    ``plant-fmi3.fmu``. ``progress``: a stage line per FMU (C generated and compiled: at which
    level, how much C, in s), and one before the compile of an FMU too large for -O2."""
    unknown = [v for v in fmi_versions if v not in FMI_LAYERS]
    if unknown or not fmi_versions:
        raise VatcInputError("--fmi", "2, 3 or both", ", ".join(unknown) or "nothing")
    out = output_dir("--out", out_dir)
    for fmi in fmi_versions:  # a target that is a folder, a read-only folder
        for role in ("controller", "plant"):
            output_folder("--out", out / f"{role}{FMI_LAYERS[fmi][3]}.fmu")
    ctrl = ControllerFunctions(model_of(scenario.model))
    ctrl_fmu, plant_fmu = fmu_specs(scenario, ctrl, model_identifier)  # checks the identifier
    plant = PlantFunctions(scenario.plant_model())
    jobs = [
        ("controller", ctrl_fmu, "controller.c", {
            "CTRL_OUT": (ctrl.outputs, codegen.CTRL_OUT_INPUTS, ctrl.outputs.name_out()),
            "CTRL_STEP": (ctrl.step, codegen.CTRL_STEP_INPUTS, codegen.CTRL_STEP_OUTPUTS),
        }),
        ("plant", plant_fmu, "plant.c", {
            "PLANT": (plant.dynamics, codegen.PLANT_INPUTS, codegen.PLANT_OUTPUTS),
        }),
    ]  # fmt: skip
    built: list[tuple[str, BuiltFmu]] = []
    with temporary_folder(prefix="vatc-fmu-") as work:
        try:
            for fmi in fmi_versions:
                for role, spec, model_file, functions in jobs:
                    start = time.perf_counter()
                    stage = f"{role} (FMI {fmi}.0)"
                    announce = None if progress is None else _prefixed(progress, stage)
                    one = _build_one(spec, model_file, functions, Path(work), out, fmi, announce)
                    built.append((role + FMI_LAYERS[fmi][3], one))
                    if progress is not None:
                        seconds = time.perf_counter() - start
                        progress(
                            f"{stage}: C generated and compiled at {one.level} "
                            f"({one.c_bytes / 1e6:.2f} MB of CasADi C), {seconds:.1f} s"
                        )
        except BaseException:
            for _, b in built:
                discard(b.archive)
            raise
    result = {}
    for role, b in built:
        result[role] = (commit(b.archive, out / f"{role}.fmu", option="--out"), b.guid)
    return result
