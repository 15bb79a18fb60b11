"""The two FMUs as the co-simulation master sees them: loaded, checked, bound once.

:class:`LoadedFmu` opens an FMU with fmpy (FMU2Slave), checks that it has the variables the
master needs (names as FMI arrays, ``q[1]``), binds ``fmi2SetReal``/``fmi2GetReal``/
``fmi2DoStep`` of its shared library once with pointer arguments, and files every log
message under the instance's name, so that a failing call can be reported with the FMU's own
words (:class:`Fault`). A wrong path, a file that is not an FMU or a missing variable is a
:class:`~vatc.errors.VatcInputError` (one line, exit 2), and so is a vatc FMU built from an
arm whose compiled-in structure differs from the scenario's (:func:`check_built_from`).
"""

from __future__ import annotations

import ctypes
import itertools
import shutil
import sys
import tempfile
import zipfile
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vatc.errors import VatcInputError

if TYPE_CHECKING:
    # fmpy is imported when the first FMU is loaded
    from fmpy.fmi2 import fmi2CallbackFunctions

    from vatc.scenarios import Scenario

FMI2_WARNING = 1
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")

_SET_GET = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p
)
_DO_STEP = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
)


def status_name(status: int) -> str:
    """The fmi2Status name of ``status`` (``fmi2Error``), or the number if it is none."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


def array_names(base: str, size: int) -> list[str]:
    """FMI array notation, 1-based: ``q[1] … q[n]``."""
    return [f"{base}[{i}]" for i in range(1, size + 1)]


def controller_inputs(n: int) -> list[str]:
    """Controller FMU inputs in the order the master sets them: q, dq, q_ref, dq_ref, ddq_ref."""
    return [v for base in ("q", "dq", "q_ref", "dq_ref", "ddq_ref") for v in array_names(base, n)]


def controller_outputs(n: int, l: int) -> list[str]:
    """Controller FMU outputs read each step: tau (first), theta_hat, e, s, lambda."""
    return (
        array_names("tau", n)
        + array_names("theta_hat", l)
        + array_names("e", n)
        + array_names("s", n)
        + ["lambda"]
    )


def plant_outputs(n: int) -> list[str]:
    """Plant FMU outputs: q, dq."""
    return array_names("q", n) + array_names("dq", n)


def plant_inputs(n: int) -> list[str]:
    """Plant FMU inputs: tau."""
    return array_names("tau", n)


@dataclass(frozen=True)
class Fault:
    """Why a run stopped early: which FMU (or the master), which call, when, and the message."""

    time: float
    source: str  # "controller", "plant" or "master"
    call: str  # e.g. "fmi2DoStep", "output", "interrupt"
    status: str  # e.g. "fmi2Error", "non-finite", "interrupted"
    message: str = ""

    def __str__(self) -> str:
        at = f"t = {self.time:.6g} s"
        if self.status == "interrupted":
            return f"interrupted (Ctrl-C) at {at}"
        if self.status == "diverged":
            return f"diverged at {at}: {self.message}"
        if self.status == "non-finite":
            return f"{self.source} FMU: non-finite output at {at}: {self.message}"
        text = f"{self.source} FMU: {self.call} returned {self.status} at {at}"
        return f"{text}: {self.message}" if self.message else text


_INSTANCES = itertools.count(1)
_MESSAGES: dict[str, deque] = {}  # instance name -> that FMU's last log messages
_CALLBACKS = None


def _dispatch_log(
    env: object,
    instance_name: bytes | None,
    status: int,
    category: bytes | None,
    message: bytes | None,
) -> None:
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    label = status_name(status)
    text = message.decode("utf-8", "replace") if message else ""
    sink = _MESSAGES.get(name)
    if sink is not None:
        sink.append((label, text))
    elif status > FMI2_WARNING:
        print(f"[{label}] {name}: {text}", file=sys.stderr)


def _shared_callbacks() -> fmi2CallbackFunctions:
    """One fmi2CallbackFunctions for every FMU the master loads.

    fmpy's logger proxy (which formats the variadic message in C) keeps a single target, so
    every FMU shares one logger, which files each message under its instance name.
    """
    global _CALLBACKS
    if _CALLBACKS is None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_dispatch_log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - the proxy ships with fmpy's wheels
            pass
        _CALLBACKS = callbacks  # kept alive for the process: the FMUs call it
    return _CALLBACKS


class LoadedFmu:
    """One FMI 2.0 co-simulation FMU, extracted, instantiated with fmpy's ``FMU2Slave``.

    Checks on load (each a one-line :class:`VatcInputError`): the file exists, is an FMU (a zip
    with ``modelDescription.xml``), is FMI 2.0 co-simulation, and has the ``inputs`` and
    ``outputs`` the master needs, with that causality. The FMU's log messages go to
    :attr:`messages` (the last ones) instead of stdout.
    """

    def __init__(
        self,
        path: str | Path,
        role: str,
        inputs: Sequence[str],
        outputs: Sequence[str],
        option: str,
    ) -> None:
        import fmpy
        from fmpy.fmi2 import FMU2Slave

        self.role = role
        self.path = Path(path)
        self.messages: deque[tuple[str, str]] = deque(maxlen=20)
        self.instance_name = f"{role}#{next(_INSTANCES)}"
        self._dir: str | None = None
        self.fmu = None
        if not self.path.is_file():
            raise VatcInputError(option, "the path of an existing .fmu file", str(path))
        if not zipfile.is_zipfile(self.path):
            raise VatcInputError(
                option, "an FMU (a zip archive with modelDescription.xml)", str(path)
            )
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as err:  # fmpy raises plain Exceptions for every kind of bad file
            reason = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise VatcInputError(
                option, "an FMU with a readable modelDescription.xml", f"{path}: {reason}"
            ) from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise VatcInputError(
                option, "an FMI 2.0 co-simulation FMU", f"{path}: FMI {md.fmiVersion}"
            )
        self.model_description = md
        self.option = option
        self.built_from = _read_built_from(self.path)
        self.variables = {v.name: v for v in md.modelVariables}
        self._check_variables(inputs, "input", option)
        self._check_variables(outputs, "output", option)

        self._dir = tempfile.mkdtemp(prefix=f"vatc-{role}-")
        try:
            fmpy.extract(str(self.path), self._dir)
            self.fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=self._dir,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=self.instance_name,
            )
        except Exception as err:
            self.close()
            raise VatcInputError(
                option, "an FMU with a binary for this platform", f"{path}: {err}"
            ) from None

        callbacks = _shared_callbacks()
        _MESSAGES[self.instance_name] = self.messages
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=False)
        except Exception as err:
            self.close()
            raise VatcInputError(option, "an FMU that instantiates", f"{path}: {err}") from None
        self.component = int(self.fmu.component)
        dll = self.fmu.dll
        # Pointer-typed prototypes, so the loop can pass addresses into numpy rows.
        self.set_real = _SET_GET(("fmi2SetReal", dll))
        self.get_real = _SET_GET(("fmi2GetReal", dll))
        self.do_step = _DO_STEP(("fmi2DoStep", dll))

    def _check_variables(self, names: Sequence[str], causality: str, option: str) -> None:
        missing = [v for v in names if v not in self.variables]
        if missing:
            shown = ", ".join(missing[:4]) + (" …" if len(missing) > 4 else "")
            raise VatcInputError(
                option,
                f"a {self.role} FMU with the {causality}s {', '.join(_bases(names))}",
                f"{self.path.name} lacks {shown}",
            )
        for base in _bases(names):
            size = sum(1 for v in names if v.startswith(base + "["))
            if size and f"{base}[{size + 1}]" in self.variables:
                what = "unknown parameters" if base == "theta_hat" else "joints"
                raise VatcInputError(
                    option,
                    f"a {self.role} FMU for {size} {what} (the scenario's arm)",
                    f"{self.path.name} has {base}[{size + 1}]",
                )
        wrong = [v for v in names if self.variables[v].causality != causality]
        if wrong:
            raise VatcInputError(
                option,
                f"{wrong[0]} to be an {causality} of the {self.role} FMU",
                f"{self.path.name}: {wrong[0]} is {self.variables[wrong[0]].causality}",
            )

    def value_references(self, names: Sequence[str]) -> np.ndarray:
        """The value references of ``names`` as a C array of fmi2ValueReference (uint32)."""
        return np.array([self.variables[v].valueReference for v in names], dtype=np.uint32)

    def set_parameters(self, values: dict[str, float | int | bool]) -> list[str]:
        """Set those of ``values`` that are parameters of this FMU, by their declared type.

        Called after instantiation, before initialisation (FMI 2.0: fixed parameters).
        """
        done = []
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None or var.causality != "parameter":
                continue
            vr = [var.valueReference]
            try:
                if var.type == "Real":
                    self.fmu.setReal(vr, [float(value)])
                elif var.type in ("Integer", "Enumeration"):
                    self.fmu.setInteger(vr, [int(value)])
                elif var.type == "Boolean":
                    self.fmu.setBoolean(vr, [bool(value)])
                else:
                    continue
            except Exception as err:
                status = int(getattr(err, "status", 3))
                raise FmuCallError(self.fault(status, f"fmi2Set{var.type} {name}", 0.0)) from None
            done.append(name)
        return done

    def last_message(self) -> str:
        """The FMU's most recent log message of status warning or worse (else the last one)."""
        for label, text in reversed(self.messages):
            if label != "fmi2OK":
                return text
        return self.messages[-1][1] if self.messages else ""

    def fault(self, status: int, call: str, t: float) -> Fault:
        return Fault(
            t, self.role, call, status_name(status), self.last_message() or "(no log message)"
        )

    def initialize(self, start: float, stop: float) -> None:
        """fmi2SetupExperiment, then enter and exit initialisation mode."""
        for call, fn in (
            (
                "fmi2SetupExperiment",
                lambda: self.fmu.fmi2SetupExperiment(self.fmu.component, 0, 0.0, start, 1, stop),
            ),
            (
                "fmi2EnterInitializationMode",
                lambda: self.fmu.fmi2EnterInitializationMode(self.fmu.component),
            ),
            (
                "fmi2ExitInitializationMode",
                lambda: self.fmu.fmi2ExitInitializationMode(self.fmu.component),
            ),
        ):
            try:
                fn()
            except Exception as err:
                status = getattr(err, "status", 3)
                raise FmuCallError(self.fault(int(status), call, start)) from None

    def close(self) -> None:
        """Terminate and free the instance, unload the library, remove the extracted files."""
        fmu, self.fmu = self.fmu, None
        if fmu is not None:
            if getattr(fmu, "component", None):
                try:
                    fmu.fmi2Terminate(fmu.component)
                except Exception:
                    pass  # a faulted FMU may refuse: free it anyway
                try:
                    fmu.freeInstance()
                except Exception:
                    pass
            else:
                try:
                    fmu.freeLibrary()
                except Exception:
                    pass
        _MESSAGES.pop(self.instance_name, None)
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def __enter__(self) -> LoadedFmu:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FmuCallError(RuntimeError):
    """An FMU call outside the loop (setup, initialisation) returned an error status."""

    def __init__(self, fault: Fault) -> None:
        self.fault = fault
        super().__init__(str(fault))


def _bases(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for v in names:
        base = v.split("[")[0]
        if base not in out:
            out.append(base)
    return out


def _read_built_from(path: Path) -> dict | None:
    """The ``BuiltFrom`` annotation of a vatc FMU (None for other FMUs or unreadable XML)."""
    from vatc.fmu_build.model_description import read_built_from

    try:
        with zipfile.ZipFile(path) as zf:
            return read_built_from(zf.read("modelDescription.xml").decode("utf-8"))
    except Exception:  # not ours to judge here: fmpy has read the file already
        return None


def structure_differences(built: dict, expected: dict) -> list[str]:
    """``key: FMU <value> vs scenario <value>`` for each compiled-in item that differs."""
    out = []
    for key, want in expected.items():
        got = built.get(key)
        same = (
            abs(float(got) - float(want)) <= 1e-12 * max(1.0, abs(float(want)))
            if isinstance(want, float) and isinstance(got, (int, float))
            else got == want
        )
        if not same:
            out.append(f"{key}: FMU {got!r} vs scenario {want!r}")
    return out


def check_built_from(fmu: LoadedFmu, scenario: Scenario) -> None:
    """Refuse (exit 2) a vatc FMU whose compiled-in arm differs from ``scenario``'s.

    A vatc FMU records what it was built from (``vatc.fmu_build.variables.built_from``): the
    arm's structure (joints, angle convention, gravity and its direction, the unknowns, the
    parameter names) is compiled into its equations, unlike the parameter values, which the
    master sets from the scenario. The controller is compared with ``scenario.model``, the
    plant with ``scenario.plant_model()``. FMUs without the record (not vatc's) pass.
    """
    from vatc.fmu_build.variables import arm_structure

    built = fmu.built_from
    if not built or "structure" not in built:
        return
    arm = scenario.model if fmu.role == "controller" else scenario.plant_model()
    diff = structure_differences(built["structure"], arm_structure(arm))
    if diff:
        raise VatcInputError(
            fmu.option,
            f"a {fmu.role} FMU built for scenario {scenario.name!r} (same arm structure)",
            f"{fmu.path.name} was built from scenario {built.get('scenario')!r}: "
            + "; ".join(diff),
        )
