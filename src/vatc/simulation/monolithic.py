"""The closed loop as one ODE (monolithic: plant (1) + controller (11)/(12)), by CVODES.

This is the continuous-time run the co-simulation of the two FMUs (``vatc.cosim``) is checked
against. State x = (q, q̇, θ̂). With q_d, q̇_d, q̈_d from the scenario's trajectory:

- controller (11): τ = Λ(q̈_d, q̇_d, q_d, θ0) − kp q̃ − kv q̃̇ + Φ_d θ̂ with the *model's*
  known θ0 (so an error of a known parameter in ``[plant]`` shows);
- update law (12) in the form (28): θ̂̇ = −λ(t)(θ̂ − θ̂_anchor) − Γ Φ_dᵀ (q̃̇ + α q̃), with
  θ̂_anchor = θ̂(0) for the variant law and 0 for σ-modification;
- plant (1): q̈ = M⁻¹(τ + d(t) − C q̇ − g) with the plant's *true* θ and θ0 and the
  disturbance d(t) = amplitude ⊙ sin(ω t) of ``[plant.disturbance]``.

Measurement noise on q̇ (robustness study) is a seeded Gaussian sequence held constant over
each communication step: the controller sees q̇ + n_k on [t_k, t_k+1). It enters CVODES as
the integrator's control ``u``, and each step of a noisy run is its own CVODES call, so
every step is a smooth sub-problem: one call over many steps with a jumping ``u`` does not
restart at the jumps (measured: single steps off by 1e-6 at rtol = 1e-10, and failures).

The grid is integrated in chunks so the run can stop at a divergence (a non-finite state,
‖q̇‖ > 10 γ̄, or an integrator failure) and keep what was computed up to then. Each chunk is
one CVODES call with the integrator's own output on the grid; a chunk doubles (from
``FIRST_CHUNK_SECONDS`` up to ``MAX_CHUNK_SECONDS``) while the run stays inside the
operating bound ‖q̇‖ ≤ γ̄ of A2, and falls back to ``FIRST_CHUNK_SECONDS`` outside it, so a
run that heads for a divergence is never integrated far past it. A failing chunk is halved
until the failing step is found. States and outputs are written by CasADi straight into the
result arrays (``Function.buffer``); the outputs (q_d, q̇_d, q̈_d, q̃, τ, λ) are evaluated
on all grid points at once, one numpy operation per instruction of their Function
(:mod:`vatc.simulation.vectorized`; a Function it cannot run goes through ``map`` in blocks of
``OUTPUT_BLOCK`` points), with the parameter vector as a broadcast column.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vatc import memory
from vatc.control import AdaptiveLaw, LambdaSchedule, Trajectory
from vatc.errors import VatcInputError
from vatc.interrupts import reraise
from vatc.model import ArmDescription, model_of
from vatc.model.spatial import Arm
from vatc.scenarios import Scenario
from vatc.simulation.divergence import first_divergence
from vatc.simulation.results import SimulationResult
from vatc.simulation.tolerances import ODE_ATOL, ODE_RTOL
from vatc.simulation.vectorized import ColumnFunction, UnsupportedOperation

RTOL = ODE_RTOL  # the names the simulator's keywords and the benchmarks use
ATOL = ODE_ATOL
FIRST_CHUNK_SECONDS = 0.1  # the first CVODES call, and every call outside ‖q̇‖ ≤ γ̄
MAX_CHUNK_SECONDS = 2.0  # the longest CVODES call (chunks double up to it inside ‖q̇‖ ≤ γ̄)
MAX_STEPS_PER_STEP = 5000  # CVODES steps allowed per grid step (h ≥ step / 5000)
GROWTH = 2  # factor from one chunk to the next inside ‖q̇‖ ≤ γ̄
OUTPUT_BLOCK = 512  # grid points per evaluation of the mapped output Function


@dataclass(frozen=True)
class MeasurementNoise:
    """Gaussian noise on the measured q̇, held over each step; ``std`` in rad/s per joint."""

    std: float | tuple[float, ...]
    seed: int = 0

    def sequence(self, n_samples: int, n: int) -> np.ndarray:
        """(n_samples, n) noise samples, n_k held on [t_k, t_k+1)."""
        std = np.broadcast_to(np.asarray(self.std, dtype=float), (n,))
        if np.any(std < 0) or not np.all(np.isfinite(std)):
            raise VatcInputError("noise std", "non-negative finite numbers", self.std)
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((n_samples, n)) * std


@dataclass(frozen=True, eq=False)  # hashed by identity: a cache key
class ClosedLoop:
    """The closed loop of one model structure as CasADi Functions.

    ``rhs``: (t, x, u, p) -> xdot, the ODE; ``outputs``: (t, x, u, p) -> (q_ref, dq_ref,
    ddq_ref, e, tau, lam). ``u`` is the q̇ measurement noise (n,), ``p`` the parameter vector
    laid out by :meth:`parameters`. One Function serves every scenario on the same arm
    structure, and the benchmark hands the same ``rhs`` to scipy.
    """

    n: int
    n_theta: int
    rhs: ca.Function
    outputs: ca.Function

    def parameters(self, scenario: Scenario, schedule: LambdaSchedule | None = None) -> np.ndarray:
        """p = (kp, kv, α, Γ, λ_a, λ_b, λ_p, θ̂_anchor, θ0_model, θ_plant, θ0_plant, d_amp, d_ω)."""
        schedule = scenario.lambda_schedule if schedule is None else schedule
        plant = scenario.plant_model()  # its values only: the structure is the loop's
        model = model_of(scenario.model)
        anchor = schedule.anchor(scenario.theta_hat0)
        amp = np.asarray(scenario.plant.disturbance_amplitude or (0.0,) * self.n, dtype=float)
        return np.concatenate(
            [
                [scenario.kp, scenario.kv, scenario.alpha],
                np.asarray(scenario.gamma, dtype=float),
                schedule.coefficients(),
                anchor,
                model.theta0,
                plant.theta(),
                plant.theta0(),
                amp,
                [scenario.plant.disturbance_omega],
            ]
        )


def closed_loop(scenario: Scenario) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``scenario``'s model structure (cached)."""
    plant = scenario.plant_model()
    if plant.n != scenario.model.n:
        raise VatcInputError("plant", "a plant with the model's joints", plant.n)
    return _closed_loop(scenario.model, _structure(scenario.model, plant), scenario.trajectory)


def _structure(model: Arm, plant: Arm) -> Arm:
    """The plant's structure: ``model`` itself when the plant differs from it only in the values
    of parameters (which reach the loop through p), so a Monte-Carlo over the true plant's
    parameters builds one loop, not one per draw."""
    if plant == model or plant.parameter_names() != model.parameter_names():
        return plant
    return model if plant.with_parameters(**model.parameter_values()) == model else plant


@lru_cache(maxsize=16)
def _closed_loop(
    description: ArmDescription, plant_description: ArmDescription, trajectory: Trajectory
) -> ClosedLoop:
    model = model_of(description)
    plant = model_of(plant_description)
    law = AdaptiveLaw(model)
    n, l = model.n, model.n_theta
    k0 = model.theta0.size
    sx = ca.SX.sym
    t, x, u = sx("t"), sx("x", 2 * n + l), sx("u", n)
    q, dq, theta_hat = x[:n], x[n : 2 * n], x[2 * n :]
    sizes = [1, 1, 1, l, 1, 1, 1, l, k0, l, plant.theta0.size, n, 1]
    p = sx("p", sum(sizes))
    parts = ca.vertsplit(p, np.cumsum([0, *sizes]).tolist())
    kp, kv, alpha, gamma, la, lb, lp, anchor, theta0, th_plant, th0_plant, amp, omega = parts
    q_ref, dq_ref, ddq_ref = trajectory.function(t)
    dq_meas = dq + u  # the controller sees the noisy velocity; the plant moves with the true one
    tau, e, _, _ = law.control_law(
        q, dq_meas, q_ref, dq_ref, ddq_ref, theta_hat, theta0, kp, kv, alpha
    )
    dtheta_hat, lam = law.update_law(
        t, q, dq_meas, q_ref, dq_ref, ddq_ref, theta_hat, anchor, theta0, alpha, gamma, la, lb, lp
    )
    disturbance = amp * ca.sin(omega * t)
    ddq = plant.forward_dynamics(q, dq, tau + disturbance, th_plant, th0_plant)
    xdot = ca.vertcat(dq, ddq, dtheta_hat)
    names = ["t", "x", "u", "p"]
    cse = {"cse": True}  # shared subexpressions once: 224 -> 180 instructions for the paper arm
    rhs = ca.Function("closed_loop", [t, x, u, p], [xdot], names, ["xdot"], cse)
    outputs = ca.Function(
        "closed_loop_outputs",
        [t, x, u, p],
        [q_ref, dq_ref, ddq_ref, e, tau, lam],
        names,
        ["q_ref", "dq_ref", "ddq_ref", "e", "tau", "lam"],
        cse,
    )
    return ClosedLoop(n=n, n_theta=l, rhs=rhs, outputs=outputs)


@lru_cache(maxsize=64)
def _integrator(loop: ClosedLoop, step: float, count: int, rtol: float, atol: float) -> ca.Function:
    """CVODES over ``count`` grid steps from t = 0, shifted to the chunk start by p[0]."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2 * loop.n + loop.n_theta)
    u = ca.SX.sym("u", loop.n)
    p = ca.SX.sym("p", 1 + loop.rhs.size1_in(3))
    ode = loop.rhs(p[0] + t, x, u, p[1:])  # p[0] is the chunk's start time
    grid = [step * (k + 1) for k in range(count)]
    opts = {
        "abstol": atol,
        "reltol": rtol,
        "max_num_steps": MAX_STEPS_PER_STEP,  # per output point, i.e. per grid step
        "disable_internal_warnings": True,
    }
    dae = {"t": t, "x": x, "u": u, "p": p, "ode": ode}
    return ca.integrator(f"cvodes_{count}", "cvodes", dae, 0.0, grid, opts)


@lru_cache(maxsize=16)
def _column_outputs(loop: ClosedLoop) -> ColumnFunction | None:
    """``loop.outputs`` over all grid points at once (numpy), or None if it cannot."""
    try:
        return ColumnFunction(loop.outputs)
    except UnsupportedOperation:
        return None


@lru_cache(maxsize=16)
def _output_map(loop: ClosedLoop, count: int) -> ca.Function:
    """``loop.outputs`` over ``count`` grid points; p (input 3) is one broadcast column."""
    return loop.outputs.map(f"closed_loop_outputs_{count}", "serial", count, [3], [])


def _bind(buffer: ca.FunctionBuffer, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]):
    """Point a Function's buffer at C-contiguous arrays: an (m, k) array is the (k, m) matrix
    column-major, so a grid of m points with k values each is a block of rows."""
    for i, a in enumerate(inputs):
        buffer.set_arg(i, a.reshape(-1).data)
    for i, a in enumerate(outputs):
        buffer.set_res(i, a.reshape(-1).data)


def simulate(
    scenario: Scenario,
    *,
    rtol: float = RTOL,
    atol: float = ATOL,
    lambda_schedule: LambdaSchedule | None = None,
    noise: MeasurementNoise | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimulationResult:
    """Integrate the closed loop of ``scenario`` on its uniform grid of ``step`` over [0, horizon].

    ``lambda_schedule`` overrides the scenario's (e.g. ``LambdaSchedule.none()`` for the
    traditional law); ``noise`` adds q̇ measurement noise; ``progress(t, horizon)`` is called
    after every chunk. A divergence does not raise: the result stops at it, with
    ``diverged_at`` and ``divergence_reason`` set.
    """
    if not (0 < rtol < 1 and 0 < atol):
        raise VatcInputError("tolerances", "0 < rtol < 1 and atol > 0", (rtol, atol))
    memory.require_simulation(
        scenario.model.n,
        scenario.model.n_theta,
        scenario.horizon,
        scenario.step,
        *scenario.grid_origin(),
    )
    started = _time.perf_counter()
    loop = closed_loop(scenario)
    schedule = scenario.lambda_schedule if lambda_schedule is None else lambda_schedule
    params = loop.parameters(scenario, schedule)
    n, step, gamma_bar = loop.n, scenario.step, scenario.gamma_bar
    n_steps = scenario.n_steps
    x0 = np.concatenate([scenario.q0, scenario.dq0, scenario.theta_hat0]).astype(float)
    noise_seq = np.zeros((n_steps + 1, n)) if noise is None else noise.sequence(n_steps + 1, n)
    states = np.empty((n_steps + 1, x0.size))  # row k: x(t_k)
    states[0] = x0
    first = max(1, int(round(FIRST_CHUNK_SECONDS / step)))
    longest = max(first, int(round(MAX_CHUNK_SECONDS / step)))

    diverged_at, reason = None, ""
    start = first_divergence(x0[None, :], x0[None, n : 2 * n], gamma_bar)
    if start is not None:
        diverged_at, reason = 0.0, start.reason
    run = _Integration(loop, step, rtol, atol, noise_seq, np.ascontiguousarray(params), states)
    k, chunk = 0, first  # k: index of the last grid point computed
    while diverged_at is None and k < n_steps:
        done, failure = run.advance(k, min(chunk, n_steps - k))
        block = states[k + 1 : k + 1 + done]
        found = first_divergence(block, block[:, n : 2 * n], gamma_bar)
        kept = block[: done if found is None else found.index + 1, n : 2 * n]
        if found is not None:
            j = found.index
            diverged_at, reason = (k + j + 1) * step, found.reason
            # keep the offending point if finite (too fast): it is the evidence
            done = j + 1 if found.column is None else j
        k += done
        if diverged_at is None and failure:
            diverged_at, reason = (k + 1) * step, f"integrator failed ({failure})"
        inside = done > 0 and float(np.einsum("ij,ij->i", kept, kept).max()) <= gamma_bar**2
        chunk = min(GROWTH * chunk, longest) if inside else first
        if progress is not None:
            progress(k * step, n_steps * step)

    x = states[: k + 1]
    time = np.arange(k + 1) * step
    q_ref, dq_ref, ddq_ref, e, tau = (np.zeros((k + 1, n)) for _ in range(5))
    lam = np.zeros(k + 1)
    results = [q_ref, dq_ref, ddq_ref, e, tau, lam[:, None]]
    columns = _column_outputs(loop)
    if columns is not None:
        columns(time[:, None], x, noise_seq[: k + 1], run.params, out=results)
    else:
        for i in range(0, k + 1, OUTPUT_BLOCK):
            rows = slice(i, min(i + OUTPUT_BLOCK, k + 1))
            buffer, evaluate = _output_map(loop, rows.stop - rows.start).buffer()
            inputs = [time[rows], x[rows], noise_seq[rows], run.params]
            _bind(buffer, inputs, [r[rows] for r in results])
            evaluate()
    return SimulationResult(
        scenario_name=scenario.name,
        time=time,
        q=x[:, :n].copy(),
        dq=x[:, n : 2 * n].copy(),
        q_ref=q_ref,
        dq_ref=dq_ref,
        ddq_ref=ddq_ref,
        e=e,
        tau=tau,
        theta_hat=x[:, 2 * n :].copy(),
        lam=lam,
        theta=np.asarray(scenario.plant_model().theta(), dtype=float),
        theta_names=tuple(scenario.model.unknown),
        diverged_at=diverged_at,
        divergence_reason=reason,
        rtol=rtol,
        atol=atol,
        wall_time=_time.perf_counter() - started,
        info={"schedule": schedule.to_mapping(), "noise": None if noise is None else vars(noise)},
    )


@dataclass(frozen=True)
class _Integration:
    """What every CVODES call of one run shares: the loop, the grid, the tolerances, the
    noise held over each step (one row per grid step), the parameter vector p and the
    state array (one row per grid point) the calls write into."""

    loop: ClosedLoop
    step: float
    rtol: float
    atol: float
    noise_seq: np.ndarray
    params: np.ndarray
    states: np.ndarray

    def advance(self, k: int, count: int) -> tuple[int, str]:
        """Integrate ``count`` grid steps from grid point k into ``states[k + 1 :]``; a failing
        call is halved until it succeeds or a single step fails. Returns (steps done, failure
        message or "")."""
        done = 0
        while done < count:
            size = count - done
            while True:
                ok, failure = self.call(k + done, size)
                if not failure or ok > 0 or size == 1 or self.per_step:
                    break
                size //= 2
            done += ok
            if failure:
                return done, failure
        return done, ""

    @property
    def per_step(self) -> bool:
        """One CVODES call per grid step: the q̇ noise ``u`` jumps at every grid point."""
        return bool(self.noise_seq.any())

    def call(self, k: int, count: int) -> tuple[int, str]:
        """``count`` grid steps from grid point k, written into ``states[k + 1 : k + 1 +
        count]``: one CVODES call, or one per step for a noisy run. Returns (steps done,
        "" or the failure message); a failed single call has done none."""
        if not self.per_step:
            return (0, failure) if (failure := self._cvodes(k, count)) else (count, "")
        for j in range(count):
            if failure := self._cvodes(k + j, 1):
                return j, failure
        return count, ""

    def _cvodes(self, k: int, count: int) -> str:
        integrator = _integrator(self.loop, self.step, count, self.rtol, self.atol)
        p = np.concatenate([[k * self.step], self.params])
        x0 = self.states[k].copy()
        buffer, evaluate = integrator.buffer()
        buffer.set_arg(0, x0.data)
        buffer.set_arg(2, p.data)
        buffer.set_arg(3, self.noise_seq[k : k + count].reshape(-1).data)
        buffer.set_res(0, self.states[k + 1 : k + 1 + count].reshape(-1).data)
        try:
            evaluate()
        except RuntimeError as err:
            reraise()  # a signal CasADi turned into a failed solve: an interruption
            return _short(err)
        if buffer.ret() != 0:
            reraise()
            return f"CVODES returned {buffer.ret()}"
        return ""


def _short(err: Exception) -> str:
    text = str(err).strip().splitlines()
    return text[-1][:160] if text else type(err).__name__
