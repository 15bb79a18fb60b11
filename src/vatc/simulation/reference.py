"""The reference closed loop: plant (1) + controller (11)/(12) as one CasADi ODE, by CVODES.

State x = (q, q̇, θ̂). With q_d, q̇_d, q̈_d from the scenario's trajectory:

- controller (11): τ = Λ(q̈_d, q̇_d, q_d, θ0) − kp q̃ − kv q̃̇ + Φ_d θ̂ with the *model's*
  known θ0 (so an error of a known parameter in ``[plant]`` shows);
- update law (12) in the form (28): θ̂̇ = −λ(t)(θ̂ − θ̂_anchor) − Γ Φ_dᵀ (q̃̇ + α q̃), with
  θ̂_anchor = θ̂(0) for the variant law and 0 for σ-modification;
- plant (1): q̈ = M⁻¹(τ + d(t) − C q̇ − g) with the plant's *true* θ and θ0 and the
  disturbance d(t) = amplitude ⊙ sin(ω t) of ``[plant.disturbance]``.

Measurement noise on q̇ (robustness study) is a seeded Gaussian sequence held constant over
each communication step: the controller sees q̇ + n_k on [t_k, t_k+1). It enters CVODES as
the integrator's piecewise-constant control ``u``, so every step is a smooth sub-problem.

The run is integrated grid chunk by grid chunk so it can stop at a divergence (a non-finite
state, ‖q̇‖ > 10 γ̄, or an integrator failure); what was computed up to then is kept.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from vatc import memory
from vatc.control import AdaptiveLaw, LambdaSchedule, Trajectory
from vatc.errors import VatcInputError
from vatc.model import ArmDescription, model_of
from vatc.scenarios import Scenario
from vatc.simulation.divergence import first_divergence
from vatc.simulation.results import SimulationResult

RTOL = 1e-10
ATOL = 1e-10
CHUNK_SECONDS = 0.1  # grid chunk integrated per CVODES call (divergence check granularity)
MAX_STEPS_PER_CHUNK = 200_000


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
        plant = model_of(scenario.plant_model())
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
                plant.theta,
                plant.theta0,
                amp,
                [scenario.plant.disturbance_omega],
            ]
        )


def closed_loop(scenario: Scenario) -> ClosedLoop:
    """The :class:`ClosedLoop` of ``scenario``'s model structure (cached)."""
    plant = scenario.plant_model()
    if plant.n != scenario.model.n:
        raise VatcInputError("plant", "a plant with the model's joints", plant.n)
    return _closed_loop(scenario.model, plant, scenario.trajectory)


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
    rhs = ca.Function("closed_loop", [t, x, u, p], [xdot], names, ["xdot"])
    outputs = ca.Function(
        "closed_loop_outputs",
        [t, x, u, p],
        [q_ref, dq_ref, ddq_ref, e, tau, lam],
        names,
        ["q_ref", "dq_ref", "ddq_ref", "e", "tau", "lam"],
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
        "max_num_steps": MAX_STEPS_PER_CHUNK,
        "disable_internal_warnings": True,
    }
    dae = {"t": t, "x": x, "u": u, "p": p, "ode": ode}
    return ca.integrator(f"cvodes_{count}", "cvodes", dae, 0.0, grid, opts)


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
        scenario.model.n, scenario.model.n_theta, scenario.horizon, scenario.step
    )
    started = _time.perf_counter()
    loop = closed_loop(scenario)
    schedule = scenario.lambda_schedule if lambda_schedule is None else lambda_schedule
    params = loop.parameters(scenario, schedule)
    n, step = loop.n, scenario.step
    n_steps = scenario.n_steps
    x0 = np.concatenate([scenario.q0, scenario.dq0, scenario.theta_hat0]).astype(float)
    noise_seq = np.zeros((n_steps + 1, n)) if noise is None else noise.sequence(n_steps + 1, n)
    chunk = max(1, int(round(CHUNK_SECONDS / step)))

    states = [x0[:, None]]
    diverged_at, reason = None, ""
    start = first_divergence(x0[None, :], x0[None, n : 2 * n], scenario.gamma_bar)
    if start is not None:
        diverged_at, reason = 0.0, start.reason
    run = _Integration(loop, step, rtol, atol, noise_seq, params)
    k = 0  # index of the last grid point computed
    while diverged_at is None and k < n_steps:
        block, failure = run.advance(k, min(chunk, n_steps - k), states[-1][:, -1])
        found = first_divergence(block.T, block[n : 2 * n].T, scenario.gamma_bar)
        if found is not None:
            j = found.index
            diverged_at, reason = (k + j + 1) * step, found.reason
            # keep the offending point if finite (too fast): it is the evidence
            block = block[:, : j + 1] if found.column is None else block[:, :j]
        states.append(block)
        k += block.shape[1]
        if diverged_at is None and failure:
            diverged_at, reason = (k + 1) * step, f"integrator failed ({failure})"
        if progress is not None:
            progress(k * step, n_steps * step)

    x = np.hstack(states)
    time = np.arange(x.shape[1]) * step
    outs = loop.outputs.map(x.shape[1])(
        time[None, :], x, noise_seq[: x.shape[1]].T, np.repeat(params[:, None], x.shape[1], 1)
    )
    q_ref, dq_ref, ddq_ref, e, tau, lam = (np.array(o).T for o in outs)
    plant = model_of(scenario.plant_model())
    return SimulationResult(
        scenario_name=scenario.name,
        time=time,
        q=x[:n].T.copy(),
        dq=x[n : 2 * n].T.copy(),
        q_ref=q_ref,
        dq_ref=dq_ref,
        ddq_ref=ddq_ref,
        e=e,
        tau=tau,
        theta_hat=x[2 * n :].T.copy(),
        lam=lam.ravel(),
        theta=plant.theta.copy(),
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
    noise held over each step (one row per grid step) and the parameter vector p."""

    loop: ClosedLoop
    step: float
    rtol: float
    atol: float
    noise_seq: np.ndarray
    params: np.ndarray

    def advance(self, k: int, count: int, x_start: np.ndarray) -> tuple[np.ndarray, str]:
        """Integrate ``count`` grid steps from grid point k; on a CVODES failure, retry step by
        step to keep every step that succeeded. Returns (states (nx, m), failure message)."""
        try:
            return self.call(k, count, x_start), ""
        except RuntimeError as err:
            if count == 1:
                return np.zeros((x_start.size, 0)), _short(err)
        done: list[np.ndarray] = []
        x = x_start
        for j in range(count):
            try:
                col = self.call(k + j, 1, x)
            except RuntimeError as err:
                return (np.hstack(done) if done else np.zeros((x_start.size, 0))), _short(err)
            done.append(col)
            x = col[:, 0]
        return np.hstack(done), ""

    def call(self, k: int, count: int, x_start: np.ndarray) -> np.ndarray:
        """One CVODES call: ``count`` grid steps from grid point k, states (nx, count)."""
        integrator = _integrator(self.loop, self.step, count, self.rtol, self.atol)
        p = np.concatenate([[k * self.step], self.params])
        out = integrator(x0=x_start, p=p, u=self.noise_seq[k : k + count].T)
        return np.array(out["xf"]).reshape(x_start.size, count)


def _short(err: Exception) -> str:
    text = str(err).strip().splitlines()
    return text[-1][:160] if text else type(err).__name__
