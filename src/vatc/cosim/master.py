"""A fixed-step FMI 2.0 co-simulation master over the controller and plant FMUs (fmpy).

The loop at each communication point t_k = k·H (k = 0 … N, N·H = horizon):

1. plant outputs q(t_k), q̇(t_k)  →  controller inputs q, dq (with q_d, q̇_d, q̈_d at t_k);
2. controller output τ(t_k) of (11) (direct feedthrough: it already depends on the inputs just
   set)  →  plant input tau;
3. doStep(t_k, H) on both FMUs: the plant integrates (1) with τ held over [t_k, t_k + H], the
   controller integrates θ̂ of (12)/(28) with its inputs held.

The plant has no direct feedthrough (q, q̇ are states), so its outputs at t_k are known before
its input is; the controller does (τ depends on q(t_k)). Reading the plant first and the
controller second is therefore the one ordering without an algebraic loop and without a step
of delay in the feedback. With all inputs set at t_k, the two doSteps are independent (their
order does not matter).

The master's own cost is kept small: the fmi2 functions of each FMU's shared library
(``fmu.dll``, loaded by fmpy) are bound once with pointer arguments, and each step passes the
addresses of rows of preallocated numpy arrays (the traces themselves), so a step is six C
calls and no allocation. The plant's outputs are written straight into the row of controller
inputs, τ straight into the row of controller outputs that is handed to the plant.

An FMU call that returns fmi2Discard, fmi2Error or fmi2Fatal stops the run, with the FMU's
last log message and the time; so does a non-finite signal and Ctrl-C. The traces up to then
are kept (:attr:`CosimResult.fault` says why the run stopped).
"""

from __future__ import annotations

import ctypes
import itertools
import math
import shutil
import sys
import tempfile
import time as _time
import zipfile
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from vatc.errors import VatcInputError
from vatc.model import ManipulatorModel, lyapunov_v
from vatc.scenarios import Scenario
from vatc.simulation.divergence import first_divergence
from vatc.simulation.results import SimulationResult

STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
FMI2_WARNING = 1
CHUNK = 1000  # steps between progress reports, finiteness checks and live sends
PROGRESS_AFTER = 1.0  # s of wall time before the first progress line

_SET_GET = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p
)
_DO_STEP = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
)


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


class _Stop(Exception):
    def __init__(self, fault: Fault, rows: int):
        self.fault = fault
        self.rows = rows


_INSTANCES = itertools.count(1)
_MESSAGES: dict[str, deque] = {}  # instance name -> that FMU's last log messages
_CALLBACKS = None


def _dispatch_log(env, instance_name, status, category, message) -> None:
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
    text = message.decode("utf-8", "replace") if message else ""
    sink = _MESSAGES.get(name)
    if sink is not None:
        sink.append((label, text))
    elif status > FMI2_WARNING:
        print(f"[{label}] {name}: {text}", file=sys.stderr)


def _shared_callbacks():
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
    ):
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

    def has(self, name: str) -> bool:
        return name in self.variables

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
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        return Fault(t, self.role, call, label, self.last_message() or "(no log message)")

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

    def __exit__(self, *exc) -> None:
        self.close()


class FmuCallError(RuntimeError):
    """An FMU call outside the loop (setup, initialisation) returned an error status."""

    def __init__(self, fault: Fault):
        self.fault = fault
        super().__init__(str(fault))


def _bases(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for v in names:
        base = v.split("[")[0]
        if base not in out:
            out.append(base)
    return out


@dataclass(kw_only=True)
class CosimResult(SimulationResult):
    """The traces of one co-simulation on the grid t_k = k·H, k = 0 … K−1.

    A :class:`vatc.simulation.results.SimulationResult` (``q, dq, q_ref, dq_ref, ddq_ref, e,
    tau (K, n)``, ``theta_hat (K, l)``, ``lam (K,)``, the true ``theta``, ``dq_norm`` = ‖q̇‖;
    ``diverged_at`` and ``divergence_reason`` from ``fault``) plus ``s (K, n)`` (the filtered
    error of the controller) and ``V (K,)`` (the halved V of (24) with the plant's true
    parameters). K < N + 1 if the run stopped early (``fault``).
    """

    traces: ClassVar[tuple[str, ...]] = (*SimulationResult.traces, "s", "V")
    csv_traces: ClassVar[tuple[str, ...]] = (*SimulationResult.csv_traces, "V")

    scenario: Scenario
    step: float
    s: np.ndarray
    V: np.ndarray
    fault: Fault | None = None
    steps: int = 0
    stepping_time: float = 0.0

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.stepping_time if self.stepping_time > 0 else math.inf


def communication_grid(scenario: Scenario, step: float | None) -> tuple[float, int]:
    """(H, N): the communication step and the number of steps over the horizon."""
    h = scenario.step if step is None else step
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h <= 0:
        raise VatcInputError("--step", "a positive step in seconds", step)
    n_steps = int(round(scenario.horizon / h))
    if n_steps < 1 or abs(n_steps * h - scenario.horizon) > 1e-9 * max(1.0, scenario.horizon):
        raise VatcInputError(
            "--step", f"a step that divides the horizon ({scenario.horizon:g} s)", step
        )
    return float(h), n_steps


#: Parameters that are the FMU's own numerics (set at build time), not the scenario's.
FMU_NUMERICS = ("n_substeps", "extrapolate_inputs")


def scenario_parameters(scenario: Scenario, role: str) -> dict[str, float | int | bool]:
    """The scenario's values of the FMU parameters (names and values as the FMU builder's).

    The master sets them into the FMUs before initialisation, so that the run is the
    scenario's whatever the FMUs were built with (one build serves both laws of ``vatc
    compare``). The controller's built-in reference is switched off: the master feeds q_d.
    """
    from vatc.fmu_build.model_description import controller_spec, plant_spec

    spec = controller_spec(scenario, {}) if role == "controller" else plant_spec(scenario)
    values = {
        v.name: v.start
        for v in spec.variables
        if v.causality == "parameter" and v.start is not None and v.name not in FMU_NUMERICS
    }
    if role == "controller":
        values["builtin_reference"] = False
    return values


def configure_from_scenario(scenario: Scenario) -> Callable[[LoadedFmu, LoadedFmu], None]:
    """A ``configure`` hook for :class:`Master` that sets :func:`scenario_parameters`."""

    def configure(controller: LoadedFmu, plant: LoadedFmu) -> None:
        controller.set_parameters(scenario_parameters(scenario, "controller"))
        plant.set_parameters(scenario_parameters(scenario, "plant"))

    return configure


class Master:
    """The co-simulation of one scenario over a controller and a plant FMU.

    ``Master(scenario, controller, plant, step=None)``; :meth:`run` returns a
    :class:`CosimResult`. ``on_chunk(rows, k0, k1)`` gets the rows k0 … k1−1 every
    :data:`CHUNK` steps (live streaming). ``configure(controller, plant)`` runs before
    initialisation (default: :func:`configure_from_scenario`); ``reference`` replaces the
    scenario's trajectory as the source of q_d, q̇_d, q̈_d. Use as a context manager, or call
    :meth:`close`.
    """

    def __init__(
        self,
        scenario: Scenario,
        controller: str | Path,
        plant: str | Path,
        *,
        step: float | None = None,
        configure: Callable[[LoadedFmu, LoadedFmu], None] | None = None,
        reference: Callable[[np.ndarray], Sequence] | None = None,
    ):
        self.scenario = scenario
        # The trajectory source: times (1, N+1) -> (q_ref, dq_ref, ddq_ref), each (n, N+1).
        self.reference = scenario.trajectory.function if reference is None else reference
        self.model = ManipulatorModel(scenario.model)
        self.n, self.l = self.model.n, self.model.n_theta
        self.step, self.n_steps = communication_grid(scenario, step)
        # The master knows the true plant (for V and the θ traces); the FMUs do not share it.
        self.truth = (
            ManipulatorModel(scenario.plant_model()) if scenario.plant.parameters else (self.model)
        )
        self._lyapunov = lyapunov_v(self.model, "halved")
        self.controller = LoadedFmu(
            controller,
            "controller",
            controller_inputs(self.n),
            controller_outputs(self.n, self.l),
            "--controller",
        )
        try:
            self.plant = LoadedFmu(
                plant, "plant", plant_inputs(self.n), plant_outputs(self.n), "--plant"
            )
        except BaseException:
            self.controller.close()
            raise
        self.configure = configure_from_scenario(scenario) if configure is None else configure

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.controller.close()
        self.plant.close()

    # -- the loop -------------------------------------------------------------------------
    def run(
        self,
        *,
        progress: bool = True,
        on_chunk: Callable[[CosimResult, int, int], None] | None = None,
    ) -> CosimResult:
        """Run the fixed-step loop of the module docstring; never raises on an FMU fault."""
        wall0 = _time.perf_counter()
        sc, n, l = self.scenario, self.n, self.l
        H, N = self.step, self.n_steps
        ctl, plant = self.controller, self.plant
        n_in, n_out = 5 * n, 3 * n + l + 1

        times = np.arange(N + 1) * H
        # U: controller inputs per row [q, dq | q_ref, dq_ref, ddq_ref]; the reference is
        # evaluated once, vectorised (a trajectory source block of an FMI toolchain).
        U = np.full((N + 1, n_in), np.nan)
        refs = self.reference(times.reshape(1, -1))
        for a, r in enumerate(refs):
            U[:, (2 + a) * n : (3 + a) * n] = np.array(r).T
        Y = np.full((N + 1, n_out), np.nan)  # controller outputs, tau first
        ctl_in_vr = ctl.value_references(controller_inputs(n))
        ctl_out_vr = ctl.value_references(controller_outputs(n, l))
        pl_out_vr = plant.value_references(plant_outputs(n))
        pl_in_vr = plant.value_references(plant_inputs(n))
        fault: Fault | None = None
        rows = 0
        stepping = 0.0
        try:
            self.configure(ctl, plant)
            ctl.initialize(0.0, sc.horizon)
            plant.initialize(0.0, sc.horizon)
            stepping, rows, fault = self._loop(
                U, Y, ctl_in_vr, ctl_out_vr, pl_out_vr, pl_in_vr, progress, on_chunk, times
            )
        except FmuCallError as err:
            fault = err.fault
        result = self._result(U, Y, times, rows, fault)
        result.steps = max(0, min(rows, N + 1) - 1)
        result.stepping_time = stepping
        result.wall_time = _time.perf_counter() - wall0
        result.info.update(
            controller=str(ctl.path),
            plant=str(plant.path),
            controller_tool=ctl.model_description.generationTool or "",
            plant_tool=plant.model_description.generationTool or "",
        )
        return result

    def _loop(self, U, Y, ctl_in_vr, ctl_out_vr, pl_out_vr, pl_in_vr, progress, on_chunk, times):
        n = self.n
        H, N = self.step, self.n_steps
        ctl, plant = self.controller, self.plant
        cc, pc = ctl.component, plant.component
        c_set, c_get, c_step = ctl.set_real, ctl.get_real, ctl.do_step
        p_set, p_get, p_step = plant.set_real, plant.get_real, plant.do_step
        n_in, n_out, n2 = U.shape[1], Y.shape[1], 2 * n
        u0, us = U.ctypes.data, U.strides[0]
        y0, ys = Y.ctypes.data, Y.strides[0]
        civ, cov = ctl_in_vr.ctypes.data, ctl_out_vr.ctypes.data
        pov, piv = pl_out_vr.ctypes.data, pl_in_vr.ctypes.data
        start = _time.perf_counter()
        last_report = start
        reported = False
        k = 0
        sent = 0
        try:
            for k0 in range(0, N + 1, CHUNK):
                k1 = min(k0 + CHUNK, N + 1)
                for k in range(k0, k1):
                    u = u0 + k * us
                    y = y0 + k * ys
                    s = p_get(pc, pov, n2, u)  # q(t_k), dq(t_k) into the controller's inputs
                    if s:
                        self._status(plant, s, "fmi2GetReal", k, k)
                    s = c_set(cc, civ, n_in, u)
                    if s:
                        self._status(ctl, s, "fmi2SetReal", k, k)
                    s = c_get(cc, cov, n_out, y)  # tau(t_k) first: direct feedthrough
                    if s:
                        self._status(ctl, s, "fmi2GetReal", k, k)
                    s = p_set(pc, piv, n, y)
                    if s:
                        self._status(plant, s, "fmi2SetReal", k, k)
                    if k == N:
                        break
                    t = k * H
                    s = c_step(cc, t, H, 1)
                    if s:
                        self._status(ctl, s, "fmi2DoStep", k, k + 1)
                    s = p_step(pc, t, H, 1)
                    if s:
                        self._status(plant, s, "fmi2DoStep", k, k + 1)
                # Between chunks: non-finite signals stop the run like an FMU error would.
                self._check_divergence(U, Y, k0, k1)
                now = _time.perf_counter()
                if progress and (now - last_report > PROGRESS_AFTER) and k1 <= N:
                    rate = k1 / (now - start)
                    print(
                        f"vatc cosim: t = {times[k1 - 1]:.3f} / {times[-1]:g} s "
                        f"({100 * k1 / (N + 1):.0f}%), {rate:,.0f} steps/s",
                        file=sys.stderr,
                        flush=True,
                    )
                    last_report, reported = now, True
                if on_chunk is not None and k1 <= N:
                    pause = _time.perf_counter()
                    on_chunk(self._result(U, Y, times, k1, None, first=sent), sent, k1)
                    sent = k1
                    start += _time.perf_counter() - pause  # the sends are not stepping
            rows, fault = N + 1, None
        except _Stop as stop:
            rows, fault = stop.rows, stop.fault
        except KeyboardInterrupt:
            rows, fault = k, Fault(float(times[k]), "master", "interrupt", "interrupted")
        stepping = _time.perf_counter() - start
        if reported and progress:
            print(f"vatc cosim: {rows - 1} steps in {stepping:.2f} s", file=sys.stderr)
        return stepping, rows, fault

    def _status(self, fmu: LoadedFmu, status: int, call: str, k: int, rows: int) -> None:
        """Warnings pass; fmi2Discard and worse stop with ``rows`` complete rows."""
        if status > FMI2_WARNING:
            raise _Stop(fmu.fault(status, call, k * self.step), rows)

    def _check_divergence(self, U, Y, k0: int, k1: int) -> None:
        """Rows k0 … k1−1: a non-finite signal or ‖q̇‖ > 10 γ̄ stops the run, as for the
        reference simulation (the too-fast row is kept as the evidence)."""
        n2 = 2 * self.n
        signals = np.hstack([U[k0:k1, :n2], Y[k0:k1]])  # plant outputs, controller outputs
        found = first_divergence(signals, U[k0:k1, self.n : n2], self.scenario.gamma_bar)
        if found is None:
            return
        k = k0 + found.index
        t = k * self.step
        if found.column is None:
            raise _Stop(Fault(t, "master", "divergence check", "diverged", found.reason), k + 1)
        names = plant_outputs(self.n) + controller_outputs(self.n, self.l)
        source = "plant" if found.column < n2 else "controller"
        msg = f"{names[found.column]} = {signals[found.index, found.column]}"
        raise _Stop(Fault(t, source, "output", "non-finite", msg), k)

    def _result(
        self, U, Y, times, rows: int, fault: Fault | None, *, first: int = 0
    ) -> CosimResult:
        """The traces of rows ``first`` … ``rows − 1`` (views into the loop's arrays)."""
        n, l = self.n, self.l
        rows = max(first, rows)
        u, y = U[first:rows], Y[first:rows]
        q, dq = u[:, :n], u[:, n : 2 * n]
        q_ref, dq_ref, ddq_ref = u[:, 2 * n : 3 * n], u[:, 3 * n : 4 * n], u[:, 4 * n : 5 * n]
        tau, theta_hat = y[:, :n], y[:, n : n + l]
        e, s_err, lam = y[:, n + l : 2 * n + l], y[:, 2 * n + l : 3 * n + l], y[:, -1]
        return CosimResult(
            scenario=self.scenario,
            scenario_name=self.scenario.name,
            theta_names=tuple(self.scenario.model.unknown),
            step=self.step,
            time=times[first:rows],
            q=q,
            dq=dq,
            q_ref=q_ref,
            dq_ref=dq_ref,
            ddq_ref=ddq_ref,
            tau=tau,
            theta_hat=theta_hat,
            e=e,
            s=s_err,
            lam=lam,
            theta=self.truth.theta,
            V=self.lyapunov(q, e, dq - dq_ref, theta_hat),
            fault=fault,
            diverged_at=None if fault is None else fault.time,
            divergence_reason="" if fault is None else str(fault),
        )

    def lyapunov(self, q, e, de, theta_hat) -> np.ndarray:
        """V of (24), halved form (NOTES.md erratum 2), with the plant's true θ, θ0 and M(q)."""
        rows = len(q)
        if rows == 0:
            return np.zeros(0)
        sc, truth = self.scenario, self.truth
        out = self._lyapunov(
            q.T,
            e.T,
            de.T,
            (theta_hat - truth.theta).T,
            truth.theta,
            truth.theta0,
            sc.kp,
            sc.kv,
            sc.alpha,
            np.array(sc.gamma),
        )
        return np.array(out).ravel()
