"""Invariance along the run: does V(t) stay within what the proof gives, and does A2 hold?

From the scenario's initial state the monolithic CVODES run (``vatc.simulation.monolithic``)
gives q̃, q̃̇, θ̃ on the uniform grid; V(t) is the halved V of (24) (the form the proof works
with, docs/errata.md erratum 2) evaluated there.

What the proof gives. With d = θ̂_anchor − θ, Young's inequality on the last term of (32)
(θ̃ᵀΓ⁻¹d ≤ ½θ̃ᵀΓ⁻¹θ̃ + ½dᵀΓ⁻¹d) and V_a ≤ ε2‖(q̃, q̃̇)‖², where ε2 is the largest eigenvalue
of [[½(kp + α kv), ½ α λM], [½ α λM, ½ λM]], (32) yields the comparison inequality

  V̇ ≤ −μ(t) V + r(t),  μ(t) = min(min(λ1, λ2)/ε2, λ(t)),  r(t) = ½ λ(t) dᵀΓ⁻¹d,

so V(t) ≤ W(t) = e^{−∫₀ᵗμ} [V(0) + ∫₀ᵗ e^{∫₀ˢμ} r(s) ds]. For λ ≡ 0 this is V(t) ≤ V(0),
i.e. V non-increasing. W is integrated on the simulation grid (trapezoids); a violation is
V(t) > W(t) (1 + 1e-6) + 1e-9, the slack covering the integration tolerances.

When λ1 > 0 or λ2 > 0 fails the proof gives nothing; W is then the μ = 0 bound
V(0) + ∫ r, reported as an observation only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vatc.interrupts import checkpoint
from vatc.model import lyapunov_v, model_of
from vatc.scenarios import Scenario
from vatc.verification.lyapunov_check import theta_anchor

SLACK_REL = 1e-6
SLACK_ABS = 1e-9


@dataclass
class InvarianceResult:
    """What the run shows about V(t) and ‖q̇(t)‖."""

    premises_hold: bool
    mu1: float
    v0: float
    v_max: float
    v_final: float
    bound_final: float
    first_bound_violation: float | None
    first_increase: float | None
    dq_max: float
    gamma_bar: float
    first_a2_violation: float | None
    diverged_at: float | None
    samples: int
    simulated: float  # seconds of simulated time

    def to_json(self) -> dict:
        return {
            "premises_hold": self.premises_hold,
            "mu1": self.mu1,
            "V0": self.v0,
            "V_max": self.v_max,
            "V_final": self.v_final,
            "bound_final": self.bound_final,
            "first_bound_violation": self.first_bound_violation,
            "first_increase": self.first_increase,
            "V_within_bound": self.first_bound_violation is None,
            "dq_max": self.dq_max,
            "gamma_bar": self.gamma_bar,
            "first_A2_violation": self.first_a2_violation,
            "A2_holds": self.first_a2_violation is None,
            "diverged_at": self.diverged_at,
            "samples": self.samples,
            "simulated_seconds": self.simulated,
        }


def epsilon2(kp: float, kv: float, alpha: float, lambda_max: float) -> float:
    """Largest eigenvalue of [[½(kp + α kv), ½ α λM], [½ α λM, ½ λM]]: V_a ≤ ε2 ‖(q̃, q̃̇)‖²."""
    a, b, c = 0.5 * (kp + alpha * kv), 0.5 * alpha * lambda_max, 0.5 * lambda_max
    return 0.5 * (a + c) + float(np.hypot(0.5 * (a - c), b))


def comparison_bound(
    time: np.ndarray, v0: float, lam: np.ndarray, mu1: float, r_coeff: float
) -> np.ndarray:
    """W(t) of the module docstring on the grid ``time``."""
    mu = np.minimum(mu1, lam) if mu1 > 0 else np.zeros_like(lam)
    r = r_coeff * lam
    dt = np.diff(time)
    big_m = np.concatenate([[0.0], np.cumsum(0.5 * (mu[1:] + mu[:-1]) * dt)])
    integrand = np.exp(big_m) * r
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * dt)])
    return np.exp(-big_m) * (v0 + integral)


def comparison_terms(
    scenario: Scenario, lam1: float, lam2: float, lambda_max: float
) -> tuple[bool, float, float]:
    """(premises λ1, λ2 > 0 hold, μ1, r coefficient ½ dᵀΓ⁻¹d) of the module docstring:
    μ(t) = min(μ1, λ(t)) and r(t) = λ(t) · r coefficient (the true plant's θ in d)."""
    premises = lam1 > 0 and lam2 > 0
    eps2 = epsilon2(scenario.kp, scenario.kv, scenario.alpha, lambda_max)
    mu1 = min(lam1, lam2) / eps2 if premises else 0.0
    d = theta_anchor(scenario) - model_of(scenario.plant_model()).theta
    r_coeff = 0.5 * float(np.sum(d * d / np.asarray(scenario.gamma, dtype=float)))
    return premises, mu1, r_coeff


def check_invariance(
    scenario: Scenario,
    lam1: float,
    lam2: float,
    lambda_max: float,
    progress: Callable[..., None] | None = None,
) -> InvarianceResult:
    """Run the reference simulation and compare V(t) with W(t), ‖q̇(t)‖ with γ̄.

    V is evaluated with the true plant (M(q) and θ of ``scenario.plant_model()``), as the
    co-simulation does: where ``[plant]`` changes a parameter, θ̃ is the error against the
    plant the run actually drove.
    """
    from vatc.simulation.monolithic import simulate

    def step(t: float, horizon: float) -> None:  # between CVODES output intervals
        checkpoint()
        if progress is not None:
            progress(t, horizon)

    run = simulate(scenario, progress=step)
    model = model_of(scenario.plant_model())
    theta = model.theta
    tt = run.theta_hat - theta[None, :]
    de = run.dq - run.dq_ref
    count = run.time.size
    v_fn = lyapunov_v(model, "halved").map(count)
    gamma = np.asarray(scenario.gamma, dtype=float)
    v = np.array(
        v_fn(
            run.q.T,
            run.e.T,
            de.T,
            tt.T,
            theta,
            model.theta0,
            scenario.kp,
            scenario.kv,
            scenario.alpha,
            gamma,
        )
    ).ravel()
    premises, mu1, r_coeff = comparison_terms(scenario, lam1, lam2, lambda_max)
    w = comparison_bound(run.time, v[0], run.lam, mu1, r_coeff)
    over = np.nonzero(v > w * (1 + SLACK_REL) + SLACK_ABS)[0]
    rises = np.nonzero(np.diff(v) > SLACK_REL * np.abs(v[:-1]) + SLACK_ABS)[0]
    speed = np.linalg.norm(run.dq, axis=1)
    a2 = np.nonzero(speed > scenario.gamma_bar)[0]
    return InvarianceResult(
        premises_hold=premises,
        mu1=mu1,
        v0=float(v[0]),
        v_max=float(np.max(v)),
        v_final=float(v[-1]),
        bound_final=float(w[-1]),
        first_bound_violation=float(run.time[over[0]]) if over.size else None,
        first_increase=float(run.time[rises[0] + 1]) if rises.size else None,
        dq_max=float(np.max(speed)),
        gamma_bar=scenario.gamma_bar,
        first_a2_violation=float(run.time[a2[0]]) if a2.size else None,
        diverged_at=run.diverged_at,
        samples=count,
        simulated=float(run.time[-1]),
    )
