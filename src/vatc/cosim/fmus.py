"""The two FMUs as the co-simulation master sees them: loaded, checked, bound once.

:func:`load_fmu` opens an FMU with fmpy (:class:`Fmu2` over FMU2Slave, :class:`Fmu3` over
FMU3Slave: one class per FMI version, as fmpy has), checks that it has the variables the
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
import zipfile
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vatc.errors import VatcInputError
from vatc.outputs import make_temporary_folder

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
# FMI 3.0: fmi3Set/GetFloat64(instance, vrs, nvr, values, nValues), fmi3DoStep with outputs
_SET_GET3 = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
    ctypes.c_size_t,
)  # fmt: skip
_DO_STEP3 = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
    ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
)  # fmt: skip


@dataclass(frozen=True)
class Element:
    """One element of an FMI 3.0 variable, named as in FMI 2.0 (``q[1]``): the master and
    the checks address elements; the FMI 3.0 calls address whole arrays."""

    name: str
    causality: str
    type: str
    valueReference: int  # of the whole variable  # noqa: N815 (fmpy's attribute name)
    index: int  # 0-based element of the array (0 for a scalar)
    size: int  # elements of the whole variable
    start: str | None


def _fmi3_elements(md: object) -> dict[str, Element]:
    """{element name: Element} of an FMI 3.0 model description (arrays as ``name[k]``)."""
    out: dict[str, Element] = {}
    for v in md.modelVariables:  # type: ignore[attr-defined]
        sizes = [int(d.start) for d in getattr(v, "dimensions", []) or [] if d.start]
        size = sizes[0] if len(sizes) == 1 else 1
        starts = str(v.start).split() if v.start is not None else None
        for k in range(size):
            name = f"{v.name}[{k + 1}]" if sizes else v.name
            start: str | None = None
            if starts:
                start = starts[k] if len(starts) == size else starts[0]
            out[name] = Element(name, v.causality, v.type, v.valueReference, k, size, start)
    return out


def status_name(status: int) -> str:
    """The fmi2Status name of ``status`` (``fmi2Error``), or the number if it is none."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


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


def load_fmu(
    path: str | Path, role: str, inputs: Sequence[str], outputs: Sequence[str], option: str
) -> LoadedFmu:
    """Open ``path`` as the ``role`` FMU: an :class:`Fmu2` or :class:`Fmu3` by its version
    (as fmpy has one class per FMI version, FMU2Slave and FMU3Slave).

    Checks on load (each a one-line :class:`VatcInputError`): the file exists, is an FMU (a zip
    with ``modelDescription.xml``), is FMI 2.0 or 3.0 co-simulation, and has the ``inputs`` and
    ``outputs`` the master needs, with that causality.
    """
    import fmpy

    if not Path(path).is_file():
        raise VatcInputError(option, "the path of an existing .fmu file", str(path))
    if not zipfile.is_zipfile(path):
        raise VatcInputError(option, "an FMU (a zip archive with modelDescription.xml)", str(path))
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as err:  # fmpy raises plain Exceptions for every kind of bad file
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise VatcInputError(
            option, "an FMU with a readable modelDescription.xml", f"{path}: {reason}"
        ) from None
    if md.fmiVersion not in FMI_CLASSES or md.coSimulation is None:
        raise VatcInputError(
            option,
            "an FMI 2.0 or 3.0 co-simulation FMU",
            f"{path}: FMI {md.fmiVersion}" + ("" if md.coSimulation else ", no co-simulation"),
        )
    return FMI_CLASSES[md.fmiVersion](path, md, role, inputs, outputs, option)


class LoadedFmu:
    """One co-simulation FMU, extracted and instantiated with fmpy (:func:`load_fmu` picks
    :class:`Fmu2` or :class:`Fmu3`). Both bind :attr:`set_real`, :attr:`get_real` and
    :attr:`do_step` with the signatures of fmi2SetReal, fmi2GetReal and fmi2DoStep, so the
    loop is the same for both versions; the FMU's log messages go to :attr:`messages` (the
    last ones) instead of stdout.
    """

    # (instance, value references, count, values) -> status; (instance, t, h, noSet) -> status
    set_real: Callable[[int, int, int, int], int]
    get_real: Callable[[int, int, int, int], int]
    do_step: Callable[[int, float, float, int], int]

    def __init__(
        self,
        path: str | Path,
        md: Any,
        role: str,
        inputs: Sequence[str],
        outputs: Sequence[str],
        option: str,
    ) -> None:
        import fmpy

        self.role = role
        self.path = Path(path)
        self.messages: deque[tuple[str, str]] = deque(maxlen=20)
        self.instance_name = f"{role}#{next(_INSTANCES)}"
        self._dir: str | None = None
        self.fmu: Any = None  # fmpy's FMU2Slave or FMU3Slave once loaded
        self.model_description = md
        self.option = option
        self.built_from = _read_built_from(self.path)
        self.variables: dict[str, Any] = self._elements(md)
        self._check_variables(inputs, "input", option)
        self._check_variables(outputs, "output", option)

        self._dir = str(make_temporary_folder(prefix=f"vatc-{role}-"))
        try:
            fmpy.extract(str(self.path), self._dir)
            self.fmu = self._slave(md)
        except Exception as err:
            self.close()
            raise VatcInputError(
                option, "an FMU with a binary for this platform", f"{path}: {err}"
            ) from None
        try:
            self._instantiate()
        except Exception as err:
            self.close()
            raise VatcInputError(option, "an FMU that instantiates", f"{path}: {err}") from None
        self.component = int(self.fmu.component)
        self._bind(self.fmu.dll)

    # -- what each FMI version does its own way ------------------------------------------
    def _elements(self, md: Any) -> dict[str, Any]:
        """{element name: variable} as the master addresses them (``q[1]``)."""
        raise NotImplementedError

    @staticmethod
    def _slave_class() -> type:
        """fmpy's slave class of the FMI version (imported when the first FMU loads)."""
        raise NotImplementedError

    def _slave(self, md: Any) -> Any:
        """fmpy's slave object over the extracted FMU."""
        return self._slave_class()(
            guid=md.guid,
            unzipDirectory=self._dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=self.instance_name,
        )

    def _instantiate(self) -> None:
        raise NotImplementedError

    def _bind(self, dll: Any) -> None:
        """Bind set_real, get_real and do_step (pointer arguments)."""
        raise NotImplementedError

    def value_references(self, names: Sequence[str]) -> np.ndarray:
        """The value references of ``names`` as a C array of fmi2ValueReference (uint32),
        the key the loop passes to :attr:`set_real`/:attr:`get_real`."""
        return np.array([self.variables[v].valueReference for v in names], dtype=np.uint32)

    def set_parameters(self, values: dict[str, float | int | bool]) -> list[str]:
        """Set those of ``values`` that are parameters of this FMU, by their declared type.

        Called after instantiation, before initialisation (fixed parameters).
        """
        raise NotImplementedError

    def _initialization(self, start: float, stop: float) -> tuple[tuple[str, Callable], ...]:
        """(call name, call) of the initialisation, in order."""
        raise NotImplementedError

    def _terminate(self, fmu: Any) -> None:
        raise NotImplementedError

    # -- shared --------------------------------------------------------------------------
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
        """Initialise for the experiment [start, stop] (each version's calls)."""
        for call, fn in self._initialization(start, stop):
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
                    self._terminate(fmu)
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


class Fmu2(LoadedFmu):
    """An FMI 2.0 FMU (fmpy's ``FMU2Slave``); its log messages through the shared callbacks."""

    def _elements(self, md: Any) -> dict[str, Any]:
        return {v.name: v for v in md.modelVariables}

    @staticmethod
    def _slave_class() -> type:
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave

    def _instantiate(self) -> None:
        callbacks = _shared_callbacks()
        _MESSAGES[self.instance_name] = self.messages
        self.fmu.instantiate(callbacks=callbacks, loggingOn=False)

    def _bind(self, dll: Any) -> None:
        # Pointer-typed prototypes, so the loop can pass addresses into numpy rows.
        self.set_real = _SET_GET(("fmi2SetReal", dll))
        self.get_real = _SET_GET(("fmi2GetReal", dll))
        self.do_step = _DO_STEP(("fmi2DoStep", dll))

    def set_parameters(self, values: dict[str, float | int | bool]) -> list[str]:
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

    def _initialization(self, start: float, stop: float) -> tuple[tuple[str, Callable], ...]:
        fmu = self.fmu
        return (
            ("fmi2SetupExperiment",
             lambda: fmu.fmi2SetupExperiment(fmu.component, 0, 0.0, start, 1, stop)),
            ("fmi2EnterInitializationMode",
             lambda: fmu.fmi2EnterInitializationMode(fmu.component)),
            ("fmi2ExitInitializationMode", lambda: fmu.fmi2ExitInitializationMode(fmu.component)),
        )  # fmt: skip

    def _terminate(self, fmu: Any) -> None:
        fmu.fmi2Terminate(fmu.component)


class Fmu3(LoadedFmu):
    """An FMI 3.0 FMU (fmpy's ``FMU3Slave``).

    The element names of FMI 2.0 (``q[1]``) address the elements of its arrays:
    :meth:`value_references` returns element references the loop passes back to
    :attr:`set_real`/:attr:`get_real`, which call ``fmi3Set/GetFloat64`` on the whole arrays.
    """

    def _elements(self, md: Any) -> dict[str, Any]:
        return _fmi3_elements(md)

    @staticmethod
    def _slave_class() -> type:
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave

    def _instantiate(self) -> None:
        def log(env: object, status: int, category: bytes, message: bytes) -> None:
            self.messages.append((status_name(status), message.decode("utf-8", "replace")))

        self.fmu.instantiate(loggingOn=False, logMessage=log)

    def _bind(self, dll: Any) -> None:
        set3, get3 = _SET_GET3(("fmi3SetFloat64", dll)), _SET_GET3(("fmi3GetFloat64", dll))
        step3 = _DO_STEP3(("fmi3DoStep", dll))
        # fmi3DoStep's outputs: kept alive with the instance (the loop passes their addresses)
        self._step_outputs = flags, last = (ctypes.c_bool * 3)(), ctypes.c_double()
        # value references key (the address of the loop's array) -> the arrays' own
        self._groups: dict[int, tuple[ctypes.Array, int]] = {}
        groups = self._groups
        event, terminate, early = (ctypes.addressof(flags) + k for k in range(3))

        def set_real(c: int, vr: int, n: int, values: int) -> int:
            vrs, nvr = groups[vr]
            return set3(c, vrs, nvr, values, n)

        def get_real(c: int, vr: int, n: int, values: int) -> int:
            vrs, nvr = groups[vr]
            return get3(c, vrs, nvr, values, n)

        def do_step(c: int, t: float, h: float, no_set: int) -> int:
            return step3(c, t, h, bool(no_set), event, terminate, early, ctypes.addressof(last))

        # the FMI 3 calls behind the FMI 2 signatures the loop uses
        self.set_real, self.get_real, self.do_step = set_real, get_real, do_step

    def value_references(self, names: Sequence[str]) -> np.ndarray:
        """FMI 3.0: ``names`` must cover whole arrays, in order; the returned array (kept
        alive by the caller) is the key under which :attr:`set_real`/:attr:`get_real` find
        the arrays' value references."""
        vrs = super().value_references(names)
        whole: list[int] = []
        k = 0
        while k < len(names):
            e = self.variables[names[k]]
            run = [self.variables[x] for x in names[k : k + e.size]]
            if (
                e.index != 0
                or [x.index for x in run] != list(range(e.size))
                or any(x.valueReference != e.valueReference for x in run)
            ):
                raise ValueError(f"{names[k]}: the names do not cover whole FMI 3.0 arrays")
            whole.append(e.valueReference)
            k += e.size
        self._groups[vrs.ctypes.data] = ((ctypes.c_uint32 * len(whole))(*whole), len(whole))
        return vrs

    def set_parameters(self, values: dict[str, float | int | bool]) -> list[str]:
        """Whole arrays, the elements not in ``values`` at their start values."""
        arrays: dict[int, list] = {}
        kinds: dict[int, str] = {}
        done = []
        for name, value in values.items():
            e = self.variables.get(name)
            if e is None or e.causality != "parameter":
                continue
            if e.valueReference not in arrays:
                same = sorted(
                    (x for x in self.variables.values() if x.valueReference == e.valueReference),
                    key=lambda x: x.index,
                )
                arrays[e.valueReference] = [x.start for x in same]
                kinds[e.valueReference] = e.type
            arrays[e.valueReference][e.index] = value
            done.append(name)
        setters = {"Float64": ("setFloat64", float), "Int32": ("setInt32", int),
                   "Enumeration": ("setInt64", int), "Boolean": ("setBoolean", None)}  # fmt: skip
        for vr, elements in arrays.items():
            method, convert = setters[kinds[vr]]
            items: list = (
                [x in (True, "true", "1", 1) for x in elements]
                if convert is None
                else [convert(float(x)) if convert is int else convert(x) for x in elements]
            )
            try:
                getattr(self.fmu, method)([vr], items)
            except Exception as err:
                status = int(getattr(err, "status", 3))
                raise FmuCallError(self.fault(status, f"fmi3{method[0].upper()}{method[1:]}",
                                              0.0)) from None  # fmt: skip
        return done

    def _initialization(self, start: float, stop: float) -> tuple[tuple[str, Callable], ...]:
        fmu = self.fmu
        return (
            ("fmi3EnterInitializationMode",
             lambda: fmu.enterInitializationMode(startTime=start, stopTime=stop)),
            ("fmi3ExitInitializationMode", lambda: fmu.exitInitializationMode()),
        )  # fmt: skip

    def _terminate(self, fmu: Any) -> None:
        fmu.terminate()


#: fmiVersion of modelDescription.xml -> the class that loads it
FMI_CLASSES: dict[str, type[LoadedFmu]] = {"2.0": Fmu2, "3.0": Fmu3}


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
