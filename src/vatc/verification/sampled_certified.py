"""A certified sampling period h*: the loop (11), (28) sampled at h with τ held keeps (32).

The controller FMU samples (q, q̇) at t_k = k·h, holds τ_k = τ(x(t_k), t_k) of (11) over
[t_k, t_k + h) and integrates θ̂ by (28) with its inputs extrapolated from t_k
(q_k + (t − t_k) q̇_k, q̇_k; :mod:`vatc.fmu_build.codegen`). The plant is (1) with τ_k.
docs/verification.md, "Certified sampling period", writes the argument out; in short:

1. The held torque is the continuous law plus δ(t) = τ_k − τ(x(t), t). Since ∂V/∂q̃̇ = M s
   (V of (24)), δ adds exactly sᵀδ to V̇; the FMU's θ̂̇ differs from (28) at x(t) by
   −ΓΦ_dᵀ(s_k − s(t)), which adds θ̃ᵀΦ_dᵀ(s(t) − s_k). So along the sampled loop, with W =
   λ1‖q̃̇‖² + λ2‖q̃‖² and (32) for the halved V (κ = ½):

     V̇ ≤ −W − λθ̃ᵀΓ⁻¹θ̃ + λθ̃ᵀΓ⁻¹d + ‖s‖‖δ‖ + ‖θ̃‖‖Φ_d‖‖s(t) − s_k‖.

2. ‖δ(t)‖ ≤ h·D̄ with D̄ ≥ sup ‖dτ/dt‖ on the set S below, ‖s(t) − s_k‖ ≤ Q̈(h + αh²/2)
   with Q̈ ≥ sup ‖q̈‖; ‖s‖ ≤ σ√W, σ = √(1/λ1 + α²/λ2); Young twice:

     V̇ ≤ −½W + ½λ(t) dᵀΓ⁻¹d + r(h),  r(h) = ½(σ D̄ h)² + ϑ̄ Φ̄ Q̈ (h + αh²/2).

3. Integrated over [0, t]: V(t) + ½∫W ≤ c0 + r(h)·t with c0 = V(0) + ½dᵀΓ⁻¹d ∫₀ᵀλ. On
   S = {V ≤ c = (1 + ε)c0, A2} the bounds of step 2 hold (ē, ϑ̄ from V ≤ c); the loop cannot
   leave {V ≤ c} before T when r(h)·T ≤ ε c0. h*(ε) solves r(h)·T = ε c0; h* is the best
   over a grid of ε (each is a valid certificate).
4. The ball: (1/t)∫₀ᵗ ‖(q̃, q̃̇)‖² ≤ (2c0/t + 2r(h))/min(λ1, λ2): the mean-square tracking
   error converges, over the horizon, to the ball of radius ρ(h) = √(2r(h)/min(λ1, λ2)).

Every figure is upward rounded (interval arithmetic of :mod:`vatc.verification.intervals`)
from certified quantities: the constants of P2–P4 (:mod:`vatc.verification.constants`), λ1,
λ2 (:mod:`vatc.verification.conditions`), and the sups of this module (branch and bound over
t or q of the model's own Functions). Assumptions, as the theorem's: A2 (‖q̇‖ ≤ γ̄); the
plant is the model with its θ0. Not covered: the FMUs' own RK4 truncation errors.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from vatc.interrupts import checkpoint
from vatc.model import ManipulatorModel, lyapunov_v
from vatc.scenarios import Scenario
from vatc.verification import intervals as iv
from vatc.verification.branch_bound import TIME_PIECES, Objective, maximize
from vatc.verification.conditions import lambda_terms
from vatc.verification.constants import Constants
from vatc.verification.lyapunov_check import theta_anchor

H_CAP = 1e-3  # s: the statement is made for h ≤ 1 ms (the extrapolated s_k uses it)
EPSILONS = tuple(10.0**k for k in np.arange(-3.0, 4.01, 0.25))  # level c = (1 + ε) c0
LAMBDA_PIECES = 4096  # upper Riemann sum of ∫λ (λ is non-increasing)
SUP_RTOL = 1e-3
SUP_BUDGET = 20_000
LABEL = "certified"


def _up(x: iv.Interval) -> float:
    return float(np.asarray(x[1]).ravel()[0])


def _lo(x: iv.Interval) -> float:
    return float(np.asarray(x[0]).ravel()[0])


def _p(x: float | np.ndarray) -> iv.Interval:
    return iv.point(np.asarray(x, dtype=float))


@dataclass
class Sups:
    """Certified sups over t ∈ [0, T] (and q for ḡ) of the desired torque and regressor."""

    tau_d: float  # sup ‖Λ_d + Φ_d θ‖ = sup ‖M(q_d)q̈_d + C q̇_d + g(q_d)‖
    dtau_d: float  # sup ‖d/dt (Λ_d + Φ_d θ)‖
    phi_d: float  # sup ‖Φ_d‖_F
    dphi_d: float  # sup ‖Φ̇_d‖_F
    g_bar: float  # sup_q ‖g(q)‖
    converged: bool
    boxes: int

    def to_json(self) -> dict:
        return {
            "tau_d": self.tau_d,
            "dtau_d": self.dtau_d,
            "phi_d": self.phi_d,
            "dphi_d": self.dphi_d,
            "g_bar": self.g_bar,
            "converged": self.converged,
            "boxes": self.boxes,
        }


def certify_sups(scenario: Scenario, model: ManipulatorModel) -> Sups:
    """The sups of :class:`Sups` by branch and bound (squared norms, root rounded up)."""
    t = ca.SX.sym("t")
    qd, dqd, ddqd = scenario.trajectory.function(t)
    theta, theta0 = ca.DM(model.theta), ca.DM(model.theta0)
    phi = model.regressor(ddqd, dqd, qd, theta0)
    tau_d = model.known_part(ddqd, dqd, qd, theta0) + ca.mtimes(phi, theta)
    p = ca.SX.sym("p", 0)
    horizon = float(scenario.horizon)
    exprs = {
        "tau_d": ca.sumsqr(tau_d),
        "dtau_d": ca.sumsqr(ca.jacobian(tau_d, t)),
        "phi_d": ca.sumsqr(phi),
        "dphi_d": ca.sumsqr(ca.jacobian(ca.vec(phi), t)),
    }
    out: dict[str, float] = {}
    converged, boxes = True, 0
    for name, expr in exprs.items():
        obj = Objective(name, t, expr, p, np.zeros(0), np.array([0.0]), np.array([horizon]))
        res = maximize(obj, rtol=SUP_RTOL, budget=SUP_BUDGET, pieces=TIME_PIECES)
        out[name] = _up(iv.sqrt(_p(max(res.upper, 0.0))))
        converged &= res.converged
        boxes += res.boxes
    q = ca.SX.sym("q", model.n)
    g = model.gravity(q, theta, theta0)
    obj = Objective(
        "g_bar",
        q,
        ca.sumsqr(g),
        p,
        np.zeros(0),
        np.full(model.n, -math.pi),
        np.full(model.n, math.pi),
    )
    res = maximize(obj, rtol=SUP_RTOL, budget=SUP_BUDGET)
    converged &= res.converged
    boxes += res.boxes
    return Sups(
        tau_d=out["tau_d"],
        dtau_d=out["dtau_d"],
        phi_d=out["phi_d"],
        dphi_d=out["dphi_d"],
        g_bar=_up(iv.sqrt(_p(max(res.upper, 0.0)))),
        converged=converged,
        boxes=boxes,
    )


def lambda_integral(scenario: Scenario) -> float:
    """An upper bound of ∫₀ᵀ λ(t) dt: λ = a e^(−bt)(t+1)^(−p) is non-increasing (a, b, p ≥ 0),
    so the left Riemann sum bounds it from above (with a relative 1e-12 for rounding)."""
    a, b, p = scenario.lambda_schedule.coefficients()
    if a == 0:
        return 0.0
    t = np.linspace(0.0, scenario.horizon, LAMBDA_PIECES + 1)[:-1]
    lam = a * np.exp(-b * t) * (t + 1.0) ** (-p)
    return float(np.sum(lam) * (scenario.horizon / LAMBDA_PIECES) * (1 + 1e-12))


@functools.cache
def _v_interval(model: ManipulatorModel) -> iv.IntervalFunction:
    return iv.IntervalFunction(lyapunov_v(model, "halved"))


def initial_v(scenario: Scenario, model: ManipulatorModel) -> float:
    """V(0) of the halved V at the scenario's initial state (upper end of its enclosure)."""
    qd0, dqd0, _ = scenario.trajectory.evaluate(0.0)
    q0, dq0 = np.asarray(scenario.q0, float), np.asarray(scenario.dq0, float)
    tt0 = np.asarray(scenario.theta_hat0, float) - model.theta
    fn = _v_interval(model)
    args = [q0, q0 - qd0, dq0 - dqd0, tt0, model.theta, model.theta0]
    args += [scenario.kp, scenario.kv, scenario.alpha, np.asarray(scenario.gamma, float)]
    ((_, hi),) = fn(*(iv.point(np.atleast_1d(np.asarray(a, float))[:, None]) for a in args))
    return float(hi.ravel()[0])


@dataclass
class Level:
    """The figures of one level c = (1 + ε) c0 (all upper bounds), and h* for it."""

    epsilon: float
    c: float
    e_bar: float  # sup ‖q̃‖ on V ≤ c
    theta_bar: float  # sup ‖θ̃‖ on V ≤ c
    tau_bar: float  # sup ‖τ‖ on S
    ddq_bar: float  # Q̈ ≥ sup ‖q̈‖
    dtau_bar: float  # D̄ ≥ sup ‖dτ/dt‖
    quad: float  # A of r(h) = A h² + B h
    lin: float  # B
    h_star: float

    def r(self, h: float) -> float:
        """r(h), upward rounded."""
        return _up(iv.add(iv.mul(_p(self.quad), iv.sq(_p(h))), iv.mul(_p(self.lin), _p(h))))

    def to_json(self) -> dict:
        return {
            "epsilon": self.epsilon,
            "c": self.c,
            "e_bar": self.e_bar,
            "theta_bar": self.theta_bar,
            "tau_bar": self.tau_bar,
            "ddq_bar": self.ddq_bar,
            "dtau_bar": self.dtau_bar,
            "r_quadratic": self.quad,
            "r_linear": self.lin,
            "h_star": self.h_star,
        }


@dataclass
class SampledCertificate:
    """h* and the ultimate bound at the scenario's step; ``status`` certified or undecided."""

    status: str  # "certified" (h* > 0 computed) or "undecided" (premises missing)
    note: str
    step: float
    h_star: float | None = None
    level: Level | None = None
    c0: float = float("nan")
    v0: float = float("nan")
    lambda_integral: float = float("nan")
    sigma: float = float("nan")
    lam1: float = float("nan")
    lam2: float = float("nan")
    sups: Sups | None = None
    inputs: dict = field(default_factory=dict)

    @property
    def covers_step(self) -> bool:
        return self.h_star is not None and self.step <= self.h_star

    def radius(self, h: float) -> float | None:
        """ρ(h) = √(2 r(h)/min(λ1, λ2)): the mean-square ball of ‖(q̃, q̃̇)‖ (for h ≤ h*)."""
        if self.level is None or self.h_star is None or h > self.h_star:
            return None
        num = iv.mul(_p(2.0), _p(self.level.r(h)))
        return _up(iv.sqrt(iv.div(num, _p(min(self.lam1, self.lam2)))))

    def v_bound(self, h: float, t: float) -> float | None:
        """c0 + r(h)·t ≥ V(t) along the sampled loop (h ≤ h*, t ≤ T)."""
        if self.level is None or self.h_star is None or h > self.h_star:
            return None
        return _up(iv.add(_p(self.c0), iv.mul(_p(self.level.r(h)), _p(t))))

    def to_json(self) -> dict:
        return {
            "label": LABEL if self.status == "certified" else "undecided",
            "status": self.status,
            "note": self.note,
            "step": self.step,
            "h_star": self.h_star,
            "covers_step": self.covers_step,
            "radius_at_step": self.radius(self.step),
            "v_bound_at_horizon": self.v_bound(self.step, self.inputs.get("horizon", 0.0)),
            "c0": self.c0,
            "V0": self.v0,
            "lambda_integral": self.lambda_integral,
            "sigma": self.sigma,
            "lambda1": self.lam1,
            "lambda2": self.lam2,
            "level": None if self.level is None else self.level.to_json(),
            "sups": None if self.sups is None else self.sups.to_json(),
            "inputs": self.inputs,
        }


def _figures(
    eps: np.ndarray | float,
    c0: np.ndarray | float,
    k: dict,
    sups: Sups,
    sigma: iv.Interval,
    horizon: float,
) -> dict[str, iv.Interval]:
    """The figures of docs/verification.md ("Certified sampling period") for the level
    c = (1 + ε)c0; every argument may be an array (broadcast: one gain set per entry)."""
    kp, kv, alpha = _p(k["kp"]), _p(k["kv"]), _p(k["alpha"])
    c = iv.mul(_p(c0), iv.add(_p(1.0), _p(eps)))
    two_c = iv.mul(_p(2.0), c)
    e_bar = iv.sqrt(iv.div(two_c, _p(k["pd16"])))  # ½(kp + αkv − α²λM)‖q̃‖² ≤ V_a ≤ c
    th_bar = iv.sqrt(iv.mul(two_c, _p(k["gamma_max"])))  # ½θ̃ᵀΓ⁻¹θ̃ ≤ c
    v_bar = _p(k["v_bar"])  # ‖q̃̇‖ ≤ γ̄ + sup‖q̇_d‖
    phi, gbar = _p(sups.phi_d), _p(sups.g_bar)
    tau_bar = iv.add(
        iv.add(_p(sups.tau_d), iv.mul(phi, th_bar)),
        iv.add(iv.mul(kp, e_bar), iv.mul(kv, v_bar)),
    )
    # ‖q̈‖ = ‖M⁻¹(τ_k − C(q, q̇)q̇ − g)‖ ≤ (τ̄ + c1γ̄² + ḡ)/λm
    ddq = iv.div(iv.add(tau_bar, iv.add(_p(k["c1_gbar2"]), gbar)), _p(k["lambda_m"]))
    # ‖s_k‖ of the FMU's update law: q_k + τq̇_k − q_d(t) within ē + h̄ v̄
    s_bar = iv.add(v_bar, iv.mul(alpha, iv.add(e_bar, iv.mul(_p(H_CAP), v_bar))))
    dtheta = iv.add(
        iv.mul(_p(k["lambda0"]), iv.add(th_bar, _p(k["d_norm"]))),
        iv.mul(iv.mul(_p(k["gamma_max"]), phi), s_bar),
    )
    # dτ/dt = τ̇_d + Φ̇_d θ̃ + Φ_d θ̂̇ − kp q̃̇ − kv q̃̈
    dtau = iv.add(
        iv.add(iv.add(_p(sups.dtau_d), iv.mul(_p(sups.dphi_d), th_bar)), iv.mul(phi, dtheta)),
        iv.add(iv.mul(kp, v_bar), iv.mul(kv, iv.add(ddq, _p(k["ddqd"])))),
    )
    coupling = iv.mul(iv.mul(th_bar, phi), ddq)  # ϑ̄ Φ̄ Q̈
    quad = iv.add(
        iv.mul(_p(0.5), iv.sq(iv.mul(sigma, dtau))), iv.mul(iv.mul(_p(0.5), alpha), coupling)
    )
    # h*: A h² + B h = R, R = ε c0 / T (rounded down); h = 2R/(B + √(B² + 4AR)), rounded down
    big_r = _p(iv.div(iv.mul(_p(c0), _p(eps)), _p(horizon))[0])
    disc = iv.sqrt(iv.add(iv.sq(coupling), iv.mul(iv.mul(_p(4.0), quad), big_r)))
    h = iv.div(iv.mul(_p(2.0), big_r), iv.add(coupling, disc))
    return {
        "c": c,
        "e_bar": e_bar,
        "theta_bar": th_bar,
        "tau_bar": tau_bar,
        "ddq_bar": ddq,
        "dtau_bar": dtau,
        "quad": quad,
        "lin": coupling,
        "h": h,
    }


def _level(eps: float, c0: float, k: dict, sups: Sups, sigma: iv.Interval, horizon: float) -> Level:
    """One level's figures as a :class:`Level` (upper ends; h* the lower end, ≤ H_CAP)."""
    f = _figures(eps, c0, k, sups, sigma, horizon)
    return Level(
        epsilon=eps,
        c=_up(f["c"]),
        e_bar=_up(f["e_bar"]),
        theta_bar=_up(f["theta_bar"]),
        tau_bar=_up(f["tau_bar"]),
        ddq_bar=_up(f["ddq_bar"]),
        dtau_bar=_up(f["dtau_bar"]),
        quad=_up(f["quad"]),
        lin=_up(f["lin"]),
        h_star=min(_lo(f["h"]), H_CAP),
    )


def _inputs(
    scenario: Scenario,
    model: ManipulatorModel,
    constants: Constants,
    kp: np.ndarray | float,
    kv: np.ndarray | float,
    alpha: np.ndarray | float,
) -> tuple[dict, np.ndarray, iv.Interval]:
    """(the figures' inputs k, c0, σ) for gains that may be arrays (λ1, λ2 > 0 and (16)
    assumed: where they fail, the entries are nan and give no h*)."""
    # the interval helpers are elementwise: arrays of gains go through as floats do
    lam1, lam2 = lambda_terms(constants, kp, kv, alpha, scenario.gamma_bar)  # type: ignore[arg-type]
    lam1_lo, lam2_lo = np.asarray(lam1[0], float), np.asarray(lam2[0], float)
    ok = (lam1_lo > 0) & (lam2_lo > 0)
    lam_big = _p(constants.lambda_M.certified)
    pd16 = iv.sub(iv.add(_p(kp), iv.mul(_p(alpha), _p(kv))), iv.mul(iv.sq(_p(alpha)), lam_big))
    ok &= np.asarray(pd16[0]) > 0
    gamma = np.asarray(scenario.gamma, dtype=float)
    d = theta_anchor(scenario) - model.theta
    gbar = scenario.gamma_bar
    kp_a, kv_a, al_a = np.broadcast_arrays(*(np.asarray(x, float) for x in (kp, kv, alpha)))
    v0 = np.array(
        [initial_v(scenario.replace(kp=float(a), kv=float(b), alpha=float(c)), model)
         for a, b, c in zip(kp_a.ravel(), kv_a.ravel(), al_a.ravel(), strict=True)]
    ).reshape(kp_a.shape)  # fmt: skip
    r_coeff = iv.mul(_p(0.5), _p(float(np.sum(d * d / gamma)) * (1 + 1e-15)))
    c0 = iv.add(_p(v0), iv.mul(r_coeff, _p(lambda_integral(scenario))))[1]
    nan = np.where(ok, 1.0, np.nan)
    sigma = iv.sqrt(
        iv.add(iv.div(_p(1.0), _p(lam1_lo * nan)), iv.div(iv.sq(_p(alpha)), _p(lam2_lo * nan)))
    )
    k = {
        "kp": kp,
        "kv": kv,
        "alpha": alpha,
        "pd16": np.asarray(pd16[0]) * nan,
        "gamma_max": float(np.max(gamma)),
        "v_bar": _up(iv.add(_p(gbar), _p(constants.dqd.upper))),
        "c1_gbar2": _up(iv.mul(_p(constants.c1.upper), iv.sq(_p(gbar)))),
        "lambda_m": constants.lambda_m.certified,
        "lambda0": scenario.lambda_schedule.coefficients()[0],
        "d_norm": float(np.linalg.norm(d)) * (1 + 1e-15),
        "ddqd": constants.ddqd.upper,
        "horizon": float(scenario.horizon),
    }
    return k, c0, sigma


def _premises(scenario: Scenario, constants: Constants, lam1: float, lam2: float) -> str | None:
    """Why no h* can be certified, or None."""
    if not (lam1 > 0 and lam2 > 0):
        return (
            f"λ1 > 0 and λ2 > 0 are not certified (λ1 ≥ {lam1:.6g}, λ2 ≥ {lam2:.6g}): "
            "(32) is not available, so no sampling period is certified"
        )
    if not constants.lambda_m.certified > 0:
        return "λm{M} > 0 is not certified (a search stopped at its budget?)"
    if scenario.plant.parameters or scenario.plant.has_disturbance():
        return (
            "the plant differs from the model (parameters or a disturbance): (32) is for the "
            "model's own plant"
        )
    return None


def certify_sampling(
    scenario: Scenario,
    model: ManipulatorModel,
    constants: Constants,
    lam1: float,
    lam2: float,
    *,
    sups: Sups | None = None,
) -> SampledCertificate:
    """h* for the scenario's gains (module docstring); ``lam1``, ``lam2``: certified lower
    bounds of λ1, λ2. Undecided (with the reason) where the premises do not hold."""
    step = float(scenario.step)
    problem = _premises(scenario, constants, lam1, lam2)
    if problem is not None:
        return SampledCertificate("undecided", problem, step)
    sups = sups or certify_sups(scenario, model)
    k, c0_arr, sigma = _inputs(scenario, model, constants, scenario.kp, scenario.kv, scenario.alpha)
    c0 = float(c0_arr)
    if not math.isfinite(float(k["pd16"])):
        return SampledCertificate("undecided", "(16) is not certified: V is not shown PD", step)
    levels = [_level(eps, c0, k, sups, sigma, scenario.horizon) for eps in EPSILONS]
    best = max(levels, key=lambda lv: lv.h_star)
    v0 = initial_v(scenario, model)
    return SampledCertificate(
        status="certified",
        note="under A2 (‖q̇‖ ≤ γ̄, the theorem's assumption), for t ∈ [0, horizon]",
        step=step,
        h_star=best.h_star,
        level=best,
        c0=c0,
        v0=v0,
        lambda_integral=lambda_integral(scenario),
        sigma=_up(sigma),
        lam1=lam1,
        lam2=lam2,
        sups=sups,
        inputs=k,
    )


@dataclass
class FamilyBest:
    """The largest h* over a grid of the gains (α, kp, kv) that satisfy the conditions."""

    h_star: float
    kp: float
    kv: float
    alpha: float
    grid: int  # gain sets tried

    def to_json(self) -> dict:
        return {
            "label": LABEL,
            "h_star": self.h_star,
            "kp": self.kp,
            "kv": self.kv,
            "alpha": self.alpha,
            "gain_sets": self.grid,
        }


ALPHAS = tuple(float(a) for a in np.geomspace(0.25, 64.0, 17))
FACTORS = tuple(float(f) for f in np.geomspace(1.001, 30.0, 12))


def family_h_star(
    scenario: Scenario,
    model: ManipulatorModel,
    constants: Constants,
    sups: Sups,
    *,
    alphas: tuple[float, ...] = ALPHAS,
    factors: tuple[float, ...] = FACTORS,
) -> FamilyBest:
    """max h* over α ∈ ``alphas`` and kp = f1·kp*(α), kv = f2·kv*(α), f1, f2 ∈ ``factors``
    (kp*, kv*: the infima of :mod:`vatc.verification.synthesis`)."""
    from vatc.verification.synthesis import gain_infima

    rows = []
    for a in alphas:
        kp_min, kv_min = gain_infima(constants, a, scenario.gamma_bar)
        for f1 in factors:
            for f2 in factors:
                rows.append((kp_min * f1, kv_min * f2, a))
    kp, kv, al = (np.array(col) for col in zip(*rows, strict=True))
    k, c0, sigma = _inputs(scenario, model, constants, kp, kv, al)
    best_h = np.zeros(kp.shape)
    for eps in EPSILONS:
        checkpoint()  # a signal stops the scan between two levels
        h = np.nan_to_num(np.asarray(_figures(eps, c0, k, sups, sigma, scenario.horizon)["h"][0]))
        best_h = np.maximum(best_h, np.minimum(h, H_CAP))
    i = int(np.argmax(best_h))
    return FamilyBest(float(best_h[i]), float(kp[i]), float(kv[i]), float(al[i]), kp.size)
