"""The Lyapunov function (24) along the closed loop: positivity and the decrease bound (32).

State x = (q̃, q̃̇, θ̃) and time t; q = q_d(t) + q̃, q̇ = q̇_d(t) + q̃̇, θ̂ = θ + θ̃. The closed
loop is built from the core Functions only: τ from ``AdaptiveLaw.control_law`` (11), q̈ from
the model's ``forward_dynamics`` (1), θ̂̇ from ``AdaptiveLaw.update_law`` (28). V̇ is the
exact total derivative ∂V/∂x · ẋ + ∂V/∂t (CasADi), the t-dependence entering through
q_d(t) in M(q) and through λ(t).

The bound checked is (32):
  V̇ ≤ −λ1‖q̃̇‖² − λ2‖q̃‖² − 2κ λ(t) θ̃ᵀΓ⁻¹θ̃ + 2κ λ(t) θ̃ᵀΓ⁻¹(θ̂_anchor − θ)
with κ the coefficient of θ̃ᵀΓ⁻¹θ̃ in V: κ = ½ gives (32) as printed (docs/errata.md erratum 2),
κ = 1 (the printed V) its own coefficients. λ1, λ2 are the certified lower bounds of the
conditions, so a violation found here is a violation of (32) for the true constants too.

The operating region (documented in docs/verification.md):
- q̃ ∈ [−ē, ē]^n with ē = max(2‖q̃(0)‖∞, 0.1 rad);
- q̇ in the ball ‖q̇‖ ≤ γ̄ of assumption A2 (sampled uniformly in that ball);
- θ̃ ∈ [−ϑ, ϑ] per entry with ϑ = max(2|θ̃(0)|, 0.1|θ|, 0.1);
- t ∈ [0, horizon].
The search is sampling plus IPOPT from the worst samples: it can find counterexamples, it
cannot certify their absence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from vatc.control import AdaptiveLaw
from vatc.interrupts import checkpoint
from vatc.model import ManipulatorModel, lyapunov_v
from vatc.model.lyapunov import KAPPA
from vatc.scenarios import Scenario

FORMS = ("printed", "halved")
REL_TOL = 1e-9  # a violation counts when V̇ − bound > REL_TOL · (1 + |V̇| + |bound|)


def theta_anchor(scenario: Scenario) -> np.ndarray:
    """θ̂_anchor of (28) and (32): θ̂(0) for the variant law, 0 for the σ-modification."""
    return scenario.lambda_schedule.anchor(scenario.theta_hat0)


@dataclass
class Region:
    """The operating region boxes (see the module docstring)."""

    e_max: float
    theta_max: np.ndarray
    gamma_bar: float
    horizon: float

    @classmethod
    def from_scenario(cls, scenario: Scenario, model: ManipulatorModel) -> Region:
        qd0, _, _ = scenario.trajectory.evaluate(0.0)
        e0 = np.asarray(scenario.q0) - qd0
        tt0 = np.asarray(scenario.theta_hat0) - model.theta
        return cls(
            e_max=max(2.0 * float(np.max(np.abs(e0))), 0.1),
            theta_max=np.maximum.reduce(
                [2.0 * np.abs(tt0), 0.1 * np.abs(model.theta), np.full(tt0.shape, 0.1)]
            ),
            gamma_bar=scenario.gamma_bar,
            horizon=scenario.horizon,
        )

    def to_json(self) -> dict:
        return {
            "e_box": self.e_max,
            "theta_tilde_box": [float(x) for x in self.theta_max],
            "dq_ball": self.gamma_bar,
            "t": [0.0, self.horizon],
        }


@dataclass
class WorstPoint:
    """The worst point found: state, time, V̇, the bound and the violation V̇ − bound."""

    e: list
    de: list
    theta_tilde: list
    t: float
    vdot: float
    bound: float

    @property
    def violation(self) -> float:
        return self.vdot - self.bound

    def to_json(self) -> dict:
        return {
            "e": self.e,
            "de": self.de,
            "theta_tilde": self.theta_tilde,
            "t": self.t,
            "vdot": self.vdot,
            "bound": self.bound,
            "violation": self.violation,
        }


@dataclass
class FormResult:
    """Findings for one form of V."""

    form: str
    samples: int
    counterexample: bool
    worst: WorstPoint
    v_min_ratio: float  # min of V / ‖x‖² found (positivity)
    v_min_point: dict = field(default_factory=dict)
    # max over the samples of (V̇ − bound)/(‖q̃‖² + ‖q̃̇‖²): how much room (32) leaves
    normalised_slack: float = float("nan")

    def to_json(self) -> dict:
        return {
            "samples": self.samples,
            "decrease_bound_32": "counterexample" if self.counterexample else "no violation found",
            # sampling plus IPOPT: a violation found is real, none found proves nothing
            "label": "counterexample" if self.counterexample else "indicative",
            "counterexample": self.counterexample,
            "worst": self.worst.to_json(),
            "v_min_ratio": self.v_min_ratio,
            "v_positive_sampled": self.v_min_ratio > 0,
            "v_min_point": self.v_min_point,
            "normalised_slack_max": self.normalised_slack,
        }


class ClosedLoopV:
    """V, V̇ and the (32) bound as Functions of (x, t) for one scenario and form."""

    def __init__(
        self, scenario: Scenario, model: ManipulatorModel, lam1: float, lam2: float, form: str
    ) -> None:
        self.scenario, self.model, self.form = scenario, model, form
        n, l = model.n, model.n_theta
        self.n, self.l = n, l
        e, de, tt, t = ca.SX.sym("e", n), ca.SX.sym("de", n), ca.SX.sym("tt", l), ca.SX.sym("t")
        theta, theta0 = ca.DM(model.theta), ca.DM(model.theta0)
        qd, dqd, ddqd = scenario.trajectory.function(t)
        q, dq, theta_hat = qd + e, dqd + de, theta + tt
        law = AdaptiveLaw(model)
        kp, kv, alpha = scenario.kp, scenario.kv, scenario.alpha
        gamma = ca.DM(scenario.gamma)
        anchor = ca.DM(theta_anchor(scenario))
        a, b, p = scenario.lambda_schedule.coefficients()
        tau = law.control_law(q, dq, qd, dqd, ddqd, theta_hat, theta0, kp, kv, alpha)[0]
        ddq = model.forward_dynamics(q, dq, tau, theta, theta0)
        dtheta, lam = law.update_law(
            t, q, dq, qd, dqd, ddqd, theta_hat, anchor, theta0, alpha, gamma, a, b, p
        )
        v = lyapunov_v(model, form)(q, e, de, tt, theta, theta0, kp, kv, alpha, gamma)
        x = ca.vertcat(e, de, tt)
        xdot = ca.vertcat(de, ddq - ddqd, dtheta)
        vdot = ca.jtimes(v, x, xdot) + ca.jacobian(v, t)
        kappa2 = 2.0 * KAPPA[form]
        gi = 1.0 / gamma
        bound = (
            -lam1 * ca.sumsqr(de)
            - lam2 * ca.sumsqr(e)
            - kappa2 * lam * ca.sum1(gi * tt * tt)
            + kappa2 * lam * ca.sum1(gi * tt * (anchor - theta))
        )
        self.x, self.t = x, t
        self.v, self.vdot, self.bound = v, vdot, bound
        self.dq_sq = ca.sumsqr(dq)
        self.fn = ca.Function(
            f"closed_loop_v_{form}",
            [x, t],
            [v, vdot, bound, self.dq_sq],
            ["x", "t"],
            ["V", "Vdot", "bound", "dq2"],
        )


def _samples(
    region: Region, scenario: Scenario, n: int, l: int, count: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Samples of the region: t in the horizon, θ̃ in its box, and (q̃, q̇) drawn two ways.

    Half uniformly (q̃ in its box, q̇ in the A2 ball); half near q̃ = q̃̇ = 0, scaled by a
    log-uniform factor in [1e-3, 1], where the terms of V̇ linear in (q̃, q̃̇) dominate (the
    printed V's cross term lives there). Near-origin samples outside A2 are dropped.
    """
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, region.horizon, count)
    _, dqd, _ = scenario.trajectory.function.map(count)(t.reshape(1, -1))
    dqd = np.array(dqd)
    direction = rng.standard_normal((n, count))
    direction /= np.linalg.norm(direction, axis=0)
    radius = region.gamma_bar * rng.uniform(0.0, 1.0, count) ** (1.0 / n)
    e = rng.uniform(-region.e_max, region.e_max, (n, count))
    de = direction * radius - dqd
    near = np.arange(count) >= count // 2
    scale = 10.0 ** rng.uniform(-3.0, 0.0, count)
    e[:, near] *= scale[near]
    de[:, near] = direction[:, near] * radius[near] * scale[near]
    inside = np.linalg.norm(dqd + de, axis=0) <= region.gamma_bar
    tt = rng.uniform(-1.0, 1.0, (l, count)) * region.theta_max[:, None]
    keep = inside | ~near
    return np.vstack([e, de, tt])[:, keep], t[keep]


def _optimise(
    cl: ClosedLoopV,
    region: Region,
    objective: ca.SX,
    starts: Sequence[np.ndarray],
    *,
    minimise: bool,
    on_sphere: bool = False,
) -> tuple[float | None, np.ndarray | None]:
    """IPOPT over the region (A2 as a constraint) from each start; best point found.

    ``on_sphere``: also hold ‖x‖ at the start's own norm. The positivity search minimises
    V/‖x‖², which is nearly constant along rays x ↦ s·x (exactly so where M does not move
    with q̃): unconstrained, IPOPT wanders along the ray and stops at its iteration cap.
    On the sphere the problem is well posed and the ratio is V/ρ²; ``objective`` must then
    be V/‖x‖² (what the result is evaluated with).
    """
    n = cl.n
    z = ca.vertcat(cl.x, cl.t)
    sign = 1.0 if minimise else -1.0
    big = 1e3 * (region.gamma_bar + 1.0)
    lbx = np.concatenate([-np.full(n, region.e_max), -np.full(n, big), -region.theta_max, [0.0]])
    ubx = np.concatenate(
        [np.full(n, region.e_max), np.full(n, big), region.theta_max, [region.horizon]]
    )
    # on the sphere: ‖x‖²/ρ² = 1 and the objective V/ρ² (ρ² a parameter per start), both
    # of order one whatever the start's radius
    rho2 = ca.SX.sym("rho2")
    if on_sphere:
        f, g = sign * cl.v / rho2, ca.vertcat(cl.dq_sq, ca.sumsqr(cl.x) / rho2)
    else:
        f, g = sign * objective, cl.dq_sq
    solver = ca.nlpsol(
        f"search_{cl.form}",
        "ipopt",
        {"x": z, "f": f, "g": g, "p": rho2},
        {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": 200,
            # with L-BFGS the positivity starts of the 4-link arms all hit the 200
            # iterations, and so did the printed V's violation starts on study-4link; the
            # exact Hessian ends in a few dozen, 1.2-8x less CPU, the same answers on
            # paper, paper-suggested, study-3link, study-4link (both angles), UR5, Panda
            # (violations as large or larger, min V/‖x‖² as low or lower but the UR5's,
            # 0.1 % higher)
            "ipopt.hessian_approximation": "exact",
        },
    )
    f_eval = ca.Function("obj", [z], [objective, cl.dq_sq])
    best_val, best_z = None, None
    for z0 in starts:
        checkpoint()  # one short native solve per start
        lbg: float | list[float] = -np.inf
        ubg: float | list[float] = region.gamma_bar**2
        radius2 = max(float(np.sum(np.asarray(z0)[:-1] ** 2)), 1e-300)
        if on_sphere:
            lbg, ubg = [-np.inf, 1.0], [region.gamma_bar**2, 1.0]
        try:
            sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=radius2)
        except RuntimeError:
            continue
        zs = np.clip(np.array(sol["x"]).ravel(), lbx, ubx)
        val, dq2 = (float(v) for v in f_eval(zs))
        if dq2 > region.gamma_bar**2 * (1 + 1e-12) or not np.isfinite(val):
            continue  # IPOPT ended outside A2: not a point of the region
        if best_val is None or sign * val < sign * best_val:
            best_val, best_z = val, zs
    return best_val, best_z


def _point(z: np.ndarray, n: int, l: int) -> dict:
    """z = (q̃, q̃̇, θ̃, t) as the JSON fields e, de, theta_tilde, t."""
    return {
        "e": [float(a) for a in z[:n]],
        "de": [float(a) for a in z[n : 2 * n]],
        "theta_tilde": [float(a) for a in z[2 * n : 2 * n + l]],
        "t": float(z[-1]),
    }


def _refine(
    cl: ClosedLoopV,
    region: Region,
    objective: ca.SX,
    sampled: np.ndarray,
    z_all: np.ndarray,
    starts: int,
    *,
    minimise: bool,
    on_sphere: bool = False,
) -> tuple[float, np.ndarray]:
    """The best sample, or IPOPT's point from the ``starts`` best samples where it does better.

    (For a minimum a tie goes to IPOPT's point, for a maximum to the sample.)
    """
    order = np.argsort(sampled if minimise else -sampled)[:starts]
    val, z = _optimise(
        cl, region, objective, [z_all[:, k] for k in order], minimise=minimise, on_sphere=on_sphere
    )
    k = int(order[0])
    if val is not None and z is not None and (val <= sampled[k] if minimise else val > sampled[k]):
        return float(val), z
    return float(sampled[k]), z_all[:, k]


def check_form(
    scenario: Scenario,
    model: ManipulatorModel,
    lam1: float,
    lam2: float,
    form: str,
    *,
    region: Region | None = None,
    samples: int = 20000,
    starts: int = 4,
    seed: int = 1,
) -> FormResult:
    """Sample and search for the worst violation of (32) and the smallest V/‖x‖²."""
    region = region or Region.from_scenario(scenario, model)
    cl = ClosedLoopV(scenario, model, lam1, lam2, form)
    n, l = cl.n, cl.l
    xs, ts = _samples(region, scenario, n, l, samples, seed)
    count = ts.size
    v, vdot, bound, _ = (np.array(a).ravel() for a in cl.fn.map(count)(xs, ts.reshape(1, -1)))
    viol = vdot - bound
    norm2 = np.sum(xs**2, axis=0)
    err2 = np.sum(xs[: 2 * n] ** 2, axis=0)
    slack = float(np.max(viol / np.maximum(err2, 1e-300)))
    ratio = v / np.maximum(norm2, 1e-300)
    z_all = np.vstack([xs, ts.reshape(1, -1)])
    # local search for the worst violation from the worst samples
    _, z_worst = _refine(cl, region, cl.vdot - cl.bound, viol, z_all, starts, minimise=False)
    vals = [float(a) for a in cl.fn(z_worst[:-1], z_worst[-1])]
    worst = WorstPoint(**_point(z_worst, n, l), vdot=vals[1], bound=vals[2])
    counter = worst.violation > REL_TOL * (1 + abs(worst.vdot) + abs(worst.bound))
    # positivity: smallest V/‖x‖² (a scale-free measure of positive definiteness)
    ratio_expr = cl.v / (ca.sumsqr(cl.x) + 1e-12)
    min_val, min_z = _refine(
        cl, region, ratio_expr, ratio, z_all, starts, minimise=True, on_sphere=True
    )
    return FormResult(
        form=form,
        samples=count,
        counterexample=bool(counter),
        worst=worst,
        v_min_ratio=float(min_val),
        normalised_slack=slack,
        v_min_point=_point(min_z, n, l),
    )


def check_lyapunov(
    scenario: Scenario,
    model: ManipulatorModel,
    lam1: float,
    lam2: float,
    *,
    region: Region | None = None,
    samples: int = 20000,
    seed: int = 1,
) -> dict[str, FormResult]:
    """Both forms of V on the scenario's operating region (``region``, if already built)."""
    region = region or Region.from_scenario(scenario, model)
    return {
        form: check_form(
            scenario, model, lam1, lam2, form, region=region, samples=samples, seed=seed
        )
        for form in FORMS
    }
