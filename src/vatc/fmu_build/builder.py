"""``build_fmus``: CasADi C code + the C FMI layer (templates/) -> controller.fmu, plant.fmu.

Each FMU is one translation unit (``sources/fmu.c`` includes the CasADi output, the model
file and the shared FMI layer), compiled with the platform C compiler (``$CC``, else ``cc``)
at ``-O2``. The FMI 2.0 headers are copied from fmpy's ``c-code`` folder (the headers of
FMI 2.0.1 as fmpy pins them). Writes are atomic: everything is built in a temporary
folder and zipped to a temporary file, and both FMUs are renamed into place only when
both have compiled.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import subprocess
import uuid
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import fmpy

from vatc.errors import VatcInputError, VatcOutputError
from vatc.fmu_build.codegen import (
    CTRL_OUT_OUTPUTS,
    ControllerFunctions,
    PlantFunctions,
    generate_c,
)
from vatc.fmu_build.model_description import (
    FmuSpec,
    config_header,
    controller_spec,
    model_description_xml,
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

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
SHARED_TEMPLATES = ("fmi2Functions.c", "model.h", "fmu.c")
CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-std=c99")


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
    """One FMU before it is moved into place: its GUID and temporary zip."""

    guid: str
    archive: Path


def fmi_headers_dir() -> Path:
    """fmpy's copy of the FMI 2.0 headers (pinned with the installed fmpy)."""
    return Path(fmpy.__file__).parent / "c-code"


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


def _sources(spec: FmuSpec, model_file: str, casadi_c: str, sizes: dict) -> tuple[str, dict]:
    """(GUID, {file name in sources/: text}) of one FMU."""
    files = {name: _template(name) for name in SHARED_TEMPLATES}
    files["model.c"] = _template(model_file)
    files["casadi_functions.c"] = casadi_c
    ident = spec.model_identifier
    for name in ("CMakeLists.txt", "buildDescription.xml"):
        files[name] = _template(name).replace("@MODEL_IDENTIFIER@", ident)
    for name in FMI_HEADERS:
        files[name] = (fmi_headers_dir() / name).read_text()
    unsigned = model_description_xml(spec, "{GUID}", ["fmu.c"]) + config_header(
        spec, "{GUID}", sizes
    )
    guid = _guid(unsigned, *(files[k] for k in sorted(files)))
    files["config.h"] = config_header(spec, guid, sizes)
    return guid, files


def _compile(source: Path, target: Path, include: Path) -> None:
    cmd = [*compiler(), *CFLAGS, f"-I{include}", str(source), "-o", str(target), "-lm"]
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


def _build_one(
    spec: FmuSpec, model_file: str, functions: list[ca.Function], work: Path, out_dir: Path
) -> BuiltFmu:
    casadi_c, sizes = generate_c(functions)
    guid, files = _sources(spec, model_file, casadi_c, sizes)
    root = work / spec.model_identifier
    (root / "sources").mkdir(parents=True)
    for name, text in files.items():
        (root / "sources" / name).write_text(text)
    (root / "modelDescription.xml").write_text(model_description_xml(spec, guid, ["fmu.c"]))
    binary_dir = root / "binaries" / fmpy.platform
    binary_dir.mkdir(parents=True)
    _compile(
        root / "sources" / "fmu.c",
        binary_dir / (spec.model_identifier + fmpy.sharedLibraryExtension),
        root / "sources",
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
    return BuiltFmu(guid=guid, archive=Path(tmp))


def fmu_specs(
    scenario: Scenario, ctrl: ControllerFunctions | None = None
) -> tuple[FmuSpec, FmuSpec]:
    """The (controller, plant) variable lists of ``scenario`` (what the XML declares).

    ``ctrl``: the controller's Functions, if already built (their Jacobians give the
    feedthrough).
    """
    if ctrl is None:
        ctrl = ControllerFunctions(model_of(scenario.model))
    return controller_spec(scenario, _feedthrough(ctrl)), plant_spec(scenario)


def _feedthrough(ctrl: ControllerFunctions) -> dict[str, list[str]]:
    """Output element -> input elements it depends on at the same instant (from CasADi)."""
    deps: dict[str, list[str]] = {}
    for block in CTRL_OUT_OUTPUTS:
        rows = ctrl.elementwise_dependencies(block)
        for k, row in enumerate(rows, start=1):
            name = block if block == "lambda" else f"{block}[{k}]"
            deps[name] = [f"{b}[{i + 1}]" for b, i in row]
    for j in range(1, ctrl.model.n_theta + 1):
        deps[f"theta_hat[{j}]"] = []  # a state: no direct feedthrough
    return deps


def build_fmus(scenario: Scenario, out_dir: str | os.PathLike) -> FmuPaths:
    """Write ``controller.fmu`` and ``plant.fmu`` for ``scenario`` into ``out_dir``.

    Raises :class:`FmuBuildError` (a :class:`VatcInputError`: one message, exit 2 in the
    CLI) when the compiler is missing or fails; then no .fmu is written or changed.
    """
    built = build_fmus_detailed(scenario, out_dir)
    return FmuPaths(controller=built["controller"][0], plant=built["plant"][0])


def build_fmus_detailed(
    scenario: Scenario, out_dir: str | os.PathLike
) -> dict[str, tuple[Path, str]]:
    """Like :func:`build_fmus`; returns {"controller": (path, GUID), "plant": (path, GUID)}."""
    out = output_dir("--out", out_dir)
    for role in ("controller", "plant"):  # a target that is a folder, a read-only folder
        output_folder("--out", out / f"{role}.fmu")
    ctrl = ControllerFunctions(model_of(scenario.model))
    plant = PlantFunctions(scenario.plant_model())
    ctrl_fmu, plant_fmu = fmu_specs(scenario, ctrl)
    jobs = [
        ("controller", ctrl_fmu, "controller.c", [ctrl.outputs, ctrl.step]),
        ("plant", plant_fmu, "plant.c", [plant.step]),
    ]
    built: list[tuple[str, BuiltFmu]] = []
    with temporary_folder(prefix="vatc-fmu-") as work:
        try:
            for role, spec, model_file, functions in jobs:
                built.append((role, _build_one(spec, model_file, functions, Path(work), out)))
        except BaseException:
            for _, b in built:
                discard(b.archive)
            raise
    result = {}
    for role, b in built:
        result[role] = (commit(b.archive, out / f"{role}.fmu", option="--out"), b.guid)
    return result
