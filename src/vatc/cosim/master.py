"""A fixed-step FMI 2.0 co-simulation master over the controller and plant FMUs (fmpy).

Two orders of the exchange at each communication point t_k = k·H (k = 0 … N, N·H = horizon):

**Gauss–Seidel** (``order="gauss-seidel"``, the default):

1. plant outputs q(t_k), q̇(t_k)  →  controller inputs q, dq (with q_d, q̇_d, q̈_d at t_k,
   which the controller uses only where it has no built-in reference: below);
2. controller output τ(t_k) of (11) (direct feedthrough: it already depends on the inputs just
   set)  →  plant input tau;
3. doStep(t_k, H) on both FMUs: the plant integrates (1) with τ held over [t_k, t_k + H], the
   controller integrates θ̂ of (12)/(28) with its inputs held.

The plant has no direct feedthrough (q, q̇ are states), so its outputs at t_k are known before
its input is; the controller does (τ depends on q(t_k)). Reading the plant first and the
controller second is therefore the one ordering without an algebraic loop and without a step
of delay in the feedback. With all inputs set at t_k, the two doSteps are independent (their
order does not matter).

**Jacobi** (``order="jacobi"``): what engines that step every FMU at once and exchange values
afterwards produce (DNV's libcosim, ECOS: all FMUs step, then every connection is
transferred). At t_k (k ≥ 1) the outputs of both FMUs are read *before* any input is set, so
τ(t_k) is the controller's output computed from the inputs of t_{k−1}: q, q̇ one step old.
Then controller ← q(t_k), q̇(t_k) and plant ← τ(t_k), and both step. At t_0 the exchange is
the Gauss–Seidel one (such engines iterate the connections during initialisation, which gives
the consistent τ(q(0))). The traces at t_k are the
signals on the wires: τ, s, e, λ as the controller output them (so e(t_k) = q(t_{k−1}) −
q_d(t_k) in this order), q, q̇ as the plant did.

**The reference**, in both orders: an engine running ``system.ssp`` has nothing feeding the
controller's reference inputs (the SSD binds ``builtin_reference = true``), so the controller
uses its built-in reference where it has one (sine–cosine trajectories), evaluated at its own
time; for other trajectories it uses the q_d(t_k) the master feeds with q(t_k). So a
Gauss–Seidel engine running ``system.ssp`` gives ``order="gauss-seidel"`` and a Jacobi one
(libcosim) ``order="jacobi"``.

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

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from vatc.cosim.fmus import (
    FMI2_WARNING,
    Fault,
    FmuCallError,
    LoadedFmu,
    check_built_from,
    load_fmu,
)
from vatc.errors import VatcInputError
from vatc.fmu_build.variables import Columns, controller_layout, plant_layout
from vatc.model import lyapunov_v, model_of
from vatc.scenarios import Scenario, step_count
from vatc.simulation.divergence import first_divergence
from vatc.simulation.results import SimulationResult

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
ORDERS = (GAUSS_SEIDEL, JACOBI)
CHUNK = 1000  # steps between progress reports, finiteness checks and live sends
PROGRESS_AFTER = 1.0  # s of wall time before the first progress line


class _Stop(Exception):
    def __init__(self, fault: Fault, rows: int) -> None:
        self.fault = fault
        self.rows = rows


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
    order: str = GAUSS_SEIDEL
    steps: int = 0
    stepping_time: float = 0.0

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.stepping_time if self.stepping_time > 0 else math.inf


def communication_grid(scenario: Scenario, step: float | None) -> tuple[float, int]:
    """(H, N): the communication step and the number of steps over the horizon."""
    h = scenario.step if step is None else step
    n_steps = step_count(scenario.horizon, h, "--step")
    return float(h), n_steps


def common_grid(rows: int, step: float, step_ref: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (k, k_ref) of a run of ``rows`` rows on the grid of ``step`` and of a reference
    on the grid of ``step_ref`` at their common grid points (one step a multiple of the other).
    """
    if step >= step_ref:
        r = int(round(step / step_ref))
        k = np.arange(rows)
        return k, k * r
    r = int(round(step_ref / step))
    k = np.arange(0, rows, r)
    return k, k // r


def wired_first(wired: Columns, side: Columns) -> Columns:
    """``side``'s elements with those ``wired`` names first, in ``wired``'s order.

    The connections go by name (the plant's q[1] to the controller's q[1], the controller's
    tau to the plant's tau), so in rows laid out this way one fmi2GetReal of the source
    writes, and one fmi2SetReal of the sink reads, every connected value in place, whatever
    order either FMU's I/O table declares.
    """
    missing = [x for x in wired.names if x not in side.names]
    if missing:
        raise ValueError(f"connections without a counterpart: {', '.join(missing)}")
    return Columns([*wired.names, *(x for x in side.names if x not in wired.names)])


#: Parameters that are the FMU's own numerics (set at build time), not the scenario's.
FMU_NUMERICS = ("n_substeps", "extrapolate_inputs")


def scenario_parameters(
    scenario: Scenario, role: str, *, builtin_reference: bool = False
) -> dict[str, float | int | bool]:
    """The scenario's values of the FMU parameters (names and values as the FMU builder's).

    The master sets them into the FMUs before initialisation, so that the run is the
    scenario's whatever the FMUs were built with (one build serves both laws of ``vatc
    compare``). The controller's built-in reference is switched off (the master feeds q_d)
    unless ``builtin_reference``: then it is on where the scenario's trajectory has one.
    """
    from vatc.fmu_build.model_description import controller_spec, plant_spec

    spec = controller_spec(scenario, {}) if role == "controller" else plant_spec(scenario)
    values = {
        v.name: v.start
        for v in spec.variables
        if v.causality == "parameter" and v.start is not None and v.name not in FMU_NUMERICS
    }
    if role == "controller":
        values["builtin_reference"] = (
            builtin_reference and scenario.trajectory.kind == "sine_cosine"
        )
    return values


def configure_from_scenario(scenario: Scenario) -> Callable[[LoadedFmu, LoadedFmu], None]:
    """A ``configure`` hook for :class:`Master` that sets :func:`scenario_parameters`, with
    the built-in reference in either order, as system.ssp binds it (the module docstring):
    one closed loop per order, the one any engine runs from system.ssp."""

    def configure(controller: LoadedFmu, plant: LoadedFmu) -> None:
        controller.set_parameters(
            scenario_parameters(scenario, "controller", builtin_reference=True)
        )
        plant.set_parameters(scenario_parameters(scenario, "plant"))

    return configure


class Master:
    """The co-simulation of one scenario over a controller and a plant FMU.

    ``Master(scenario, controller, plant, step=None, order="gauss-seidel")`` (``order``: the
    module docstring); :meth:`run` returns a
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
        order: str = GAUSS_SEIDEL,
    ) -> None:
        if order not in ORDERS:
            raise VatcInputError("--order", " or ".join(ORDERS), order)
        self.order = order
        self.scenario = scenario
        # The trajectory source: times (1, N+1) -> (q_ref, dq_ref, ddq_ref), each (n, N+1).
        self.reference = scenario.trajectory.function if reference is None else reference
        self.model = model_of(scenario.model)
        self.n, self.l = self.model.n, self.model.n_theta
        self.step, self.n_steps = communication_grid(scenario, step)
        # The master knows the true plant (for V and the θ traces); the FMUs do not share it.
        self.truth = model_of(scenario.plant_model())
        self._lyapunov = lyapunov_v(self.model, "halved")
        # The FMUs' I/O layouts (their tables in vatc.fmu_build.variables) and the master's
        # rows: U the controller's inputs, the plant's outputs first; Y the controller's
        # outputs, the plant's inputs first. Every trace is read from them by name.
        self.plant_io = plant_layout(scenario.plant_model())
        ctl_io = controller_layout(scenario.model)
        self.u_columns = wired_first(self.plant_io.outputs, ctl_io.inputs)
        self.y_columns = wired_first(self.plant_io.inputs, ctl_io.outputs)
        self.controller = load_fmu(
            controller, "controller", self.u_columns.names, self.y_columns.names, "--controller"
        )
        try:
            self.plant = load_fmu(
                plant,
                "plant",
                self.plant_io.inputs.names,
                self.plant_io.outputs.names,
                "--plant",
            )
        except BaseException:
            self.controller.close()
            raise
        try:  # FMUs built from another arm: one line, exit 2 (issue 9)
            check_built_from(self.controller, scenario)
            check_built_from(self.plant, scenario)
        except BaseException:
            self.close()
            raise
        if configure is None:
            configure = configure_from_scenario(scenario)
        self.configure = configure

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.controller.close()
        self.plant.close()

    # -- the loop -------------------------------------------------------------------------
    def run(
        self,
        *,
        progress: Callable[[float, float], None] | None = None,
        on_chunk: Callable[[CosimResult, int, int], None] | None = None,
    ) -> CosimResult:
        """Run the fixed-step loop of the module docstring; never raises on an FMU fault."""
        wall0 = _time.perf_counter()
        sc = self.scenario
        H, N = self.step, self.n_steps
        ctl, plant = self.controller, self.plant
        cols_u, cols_y = self.u_columns, self.y_columns

        times = np.arange(N + 1) * H
        # U: controller inputs per row [q, dq | q_ref, dq_ref, ddq_ref] (u_columns); the
        # reference is evaluated once, vectorised (a trajectory source block of an FMI
        # toolchain).
        U = np.full((N + 1, len(cols_u)), np.nan)
        refs = self.reference(times.reshape(1, -1))
        for name, r in zip(("q_ref", "dq_ref", "ddq_ref"), refs, strict=True):
            U[:, cols_u.slice(name)] = np.array(r).T
        Y = np.full((N + 1, len(cols_y)), np.nan)  # controller outputs, tau first
        ctl_in_vr = ctl.value_references(cols_u.names)
        ctl_out_vr = ctl.value_references(cols_y.names)
        pl_out_vr = plant.value_references(self.plant_io.outputs.names)
        pl_in_vr = plant.value_references(self.plant_io.inputs.names)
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

    def _loop(
        self,
        U: np.ndarray,
        Y: np.ndarray,
        ctl_in_vr: np.ndarray,
        ctl_out_vr: np.ndarray,
        pl_out_vr: np.ndarray,
        pl_in_vr: np.ndarray,
        progress: Callable[[float, float], None] | None,
        on_chunk: Callable[[CosimResult, int, int], None] | None,
        times: np.ndarray,
    ) -> tuple[float, int, Fault | None]:
        H, N = self.step, self.n_steps
        ctl, plant = self.controller, self.plant
        cc, pc = ctl.component, plant.component
        jacobi = self.order == JACOBI
        c_set, c_get, c_step = ctl.set_real, ctl.get_real, ctl.do_step
        p_set, p_get, p_step = plant.set_real, plant.get_real, plant.do_step
        n_in, n_out = U.shape[1], Y.shape[1]
        # the plant's outputs are the first columns of U, its inputs those of Y (wired_first)
        n2, n = len(self.plant_io.outputs), len(self.plant_io.inputs)
        u0, us = U.ctypes.data, U.strides[0]
        y0, ys = Y.ctypes.data, Y.strides[0]
        civ, cov = ctl_in_vr.ctypes.data, ctl_out_vr.ctypes.data
        pov, piv = pl_out_vr.ctypes.data, pl_in_vr.ctypes.data
        start = _time.perf_counter()
        last_report = start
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
                    if jacobi and k:  # tau(t_k) from the inputs of t_(k-1), then the exchange
                        s = c_get(cc, cov, n_out, y)
                        if s:
                            self._status(ctl, s, "fmi2GetReal", k, k)
                    s = c_set(cc, civ, n_in, u)
                    if s:
                        self._status(ctl, s, "fmi2SetReal", k, k)
                    if not (jacobi and k):  # tau(t_k) from q(t_k): direct feedthrough
                        s = c_get(cc, cov, n_out, y)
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
                    progress(float(times[k1 - 1]), float(times[-1]))  # e.g. render.Progress
                    last_report = now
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
        return stepping, rows, fault

    def _status(self, fmu: LoadedFmu, status: int, call: str, k: int, rows: int) -> None:
        """Warnings pass; fmi2Discard and worse stop with ``rows`` complete rows."""
        if status > FMI2_WARNING:
            raise _Stop(fmu.fault(status, call, k * self.step), rows)

    def _check_divergence(self, U: np.ndarray, Y: np.ndarray, k0: int, k1: int) -> None:
        """Rows k0 … k1−1: a non-finite signal or ‖q̇‖ > 10 γ̄ stops the run, as for the
        reference simulation (the too-fast row is kept as the evidence)."""
        plant_out = self.plant_io.outputs
        n2 = len(plant_out)
        signals = np.hstack([U[k0:k1, :n2], Y[k0:k1]])  # plant outputs, controller outputs
        dq = self.u_columns.take(U[k0:k1], "dq")
        found = first_divergence(signals, dq, self.scenario.gamma_bar)
        if found is None:
            return
        k = k0 + found.index
        t = k * self.step
        if found.column is None:
            raise _Stop(Fault(t, "master", "divergence check", "diverged", found.reason), k + 1)
        names = [*plant_out.names, *self.y_columns.names]
        source = "plant" if found.column < n2 else "controller"
        msg = f"{names[found.column]} = {signals[found.index, found.column]}"
        raise _Stop(Fault(t, source, "output", "non-finite", msg), k)

    def _result(
        self,
        U: np.ndarray,
        Y: np.ndarray,
        times: np.ndarray,
        rows: int,
        fault: Fault | None,
        *,
        first: int = 0,
    ) -> CosimResult:
        """The traces of rows ``first`` … ``rows − 1`` (views into the loop's arrays)."""
        rows = max(first, rows)
        u, y = U[first:rows], Y[first:rows]
        cu, cy = self.u_columns, self.y_columns
        q, dq = cu.take(u, "q"), cu.take(u, "dq")
        q_ref, dq_ref, ddq_ref = (cu.take(u, b) for b in ("q_ref", "dq_ref", "ddq_ref"))
        tau, theta_hat, e, s_err = (cy.take(y, b) for b in ("tau", "theta_hat", "e", "s"))
        lam = cy.take(y, "lambda")
        return CosimResult(
            scenario=self.scenario,
            scenario_name=self.scenario.name,
            theta_names=tuple(self.scenario.model.unknown),
            step=self.step,
            order=self.order,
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
            theta=self.truth.theta.copy(),  # the run's own copy, not the shared model's
            V=self.lyapunov(q, q - q_ref, dq - dq_ref, theta_hat),
            fault=fault,
            diverged_at=None if fault is None else fault.time,
            divergence_reason="" if fault is None else str(fault),
        )

    def lyapunov(
        self, q: np.ndarray, e: np.ndarray, de: np.ndarray, theta_hat: np.ndarray
    ) -> np.ndarray:
        """V of (24), halved form (docs/errata.md erratum 2), with the plant's true θ, θ0, M(q)."""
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
