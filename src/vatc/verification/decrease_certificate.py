"""A certified decrease (32) on the operating region: interval branch and bound on V̇ − bound.

For the halved V (κ = ½, docs/errata.md erratum 2) the quantity to bound is

  g = V̇ − [−λ1‖q̃̇‖² − λ2‖q̃‖² − λ θ̃ᵀΓ⁻¹θ̃ + λ θ̃ᵀΓ⁻¹(θ̂_anchor − θ)],

over q̃ ∈ [−ē, ē]^n, q̃̇ with ‖q̇_d(t) + q̃̇‖ ≤ γ̄ (A2), θ̃, the reference's phase t and
λ ∈ [0, λ0]. (32) holds on the region iff sup g ≤ 0.

**Lemma (θ̃ and λ drop out exactly).** V̇ = ∂V/∂q·q̇ + ∂V/∂q̃·q̃̇ + sᵀ(τ − C(q, q̇)q̇ − g(q)
− M q̈_d) + θ̃ᵀΓ⁻¹θ̂̇, because ∂V/∂q̃̇ = M(q)s and M(q̈ − q̈_d) = τ − Cq̇ − g − Mq̈_d by (1).
τ of (11) is affine in θ̂ with coefficient Φ_d, so θ̃ enters the third term as sᵀΦ_dθ̃; by
(28) the last term is −λθ̃ᵀΓ⁻¹(θ̃ − (θ̂_anchor − θ)) − θ̃ᵀΦ_dᵀs. The two sᵀΦ_dθ̃ cancel and
the λ-terms are those of the bound, so g(q̃, q̃̇, θ̃, t, λ) = g(q̃, q̃̇, 0, t, 0) for every θ̃
and every λ ≥ 0. The certificate is computed for that expression, built as written above
(no M⁻¹: the model's M, C, g, τ and V), so θ̃ and λ are covered without a box. (For the
printed V the cross term −θ̃ᵀΦ_dᵀs stays: its counterexample comes from
:mod:`vatc.verification.lyapunov_check`.) Tests compare g with V̇ − bound of the CasADi
closed loop and with a numpy V̇.

**Core and shell.** g and its gradient in z = (q̃, q̃̇) vanish at z = 0, so no enclosure of g
on a box around 0 can be negative. The region is split into
- the core |z_i| ≤ r_i: Taylor with the integral remainder, g(z) = ∫₀¹(1 − u) zᵀ∇²g(uz) z du
  ≤ ½ λ⁺ ‖z‖², with λ⁺ an upper bound of λmax of the interval Hessian over the core (and a
  slice of t): Weyl, λmax(H_c) + ‖H_r‖₂ (LAPACK rounding margin included). λ⁺ < 0 proves
  the core with the margin g ≤ −½|λ⁺|‖z‖²;
- the shell, 4n slabs (z_i ≥ r_i or z_i ≤ −r_i, the other coordinates over the region), by
  the branch and bound of :func:`vatc.verification.branch_bound.search` on g: converged with
  rtol ½ means sup g ≤ ½·(best value) < 0 there. Boxes wholly outside A2 are dropped; a box
  centre outside A2 is no witness.

Three answers: ``proved`` (both parts, margins stated), ``counterexample`` (a point of the
region where the interval enclosure of g is > 0), ``undecided`` (budget spent: the box with
the largest bound is reported; or the time allowed, :data:`SECONDS`, was spent deriving g,
its Hessian and the core's bound — a 7-joint arm — so the shell is not searched at all).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from vatc.control import AdaptiveLaw
from vatc.model import ManipulatorModel
from vatc.scenarios import Scenario
from vatc.verification import intervals as iv
from vatc.verification.branch_bound import Objective, search
from vatc.verification.lyapunov_check import Region
from vatc.verification.tensor_norm import functional_upper, norm_bound

PROVED, COUNTEREXAMPLE, UNDECIDED = "proved", "counterexample", "undecided"
LABELS = {PROVED: "certified", COUNTEREXAMPLE: "counterexample", UNDECIDED: "undecided"}
CORE_E = 0.02  # rad: half-width of the core in q̃
CORE_DE = 0.05  # rad/s: in q̃̇
CORE_T_SLICES = 512  # slices of the phase for the core's Hessian
SHELL_RTOL = 0.5
BUDGET = 100_000  # boxes of the shell search
SECONDS = 3.0  # and at most this long (vatc verify stays a few seconds)


def phase_range(scenario: Scenario) -> float:
    """The t-range that covers every phase of the reference: one period of a sine–cosine
    reference (g depends on t only through q_d(t) once λ is gone), else the horizon."""
    traj = scenario.trajectory
    if traj.kind == "sine_cosine":
        omega = abs(float(traj.get("omega")))  # type: ignore[arg-type]
        if omega > 0:
            return min(float(scenario.horizon), 2.0 * math.pi / omega)
    return float(scenario.horizon)


def decrease_gap(
    scenario: Scenario, model: ManipulatorModel, lam1: float, lam2: float
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(x = (q̃, q̃̇, t), g of the lemma, ‖q̇‖², z = (q̃, q̃̇)) for the halved V, θ̃ = 0, λ = 0.

    With V = ½q̃̇ᵀMq̃̇ + αq̃̇ᵀMq̃ + ½(kp + αkv)‖q̃‖² (θ̃ = 0) and τ = τ_d − kp q̃ − kv q̃̇ (11)
    (τ_d = Λ_d + Φ_dθ, the law at q̃ = q̃̇ = 0), the PD terms of ∂V/∂q̃·q̃̇ + sᵀτ combine
    exactly, (kp + αkv)q̃ᵀq̃̇ − kp sᵀq̃ − kv sᵀq̃̇ = −αkp‖q̃‖² − kv‖q̃̇‖², and are written so:
    left to interval arithmetic their large cross terms would not cancel. So

      g = ½q̃̇ᵀṀq̃̇ + αq̃̇ᵀṀq̃ + αq̃̇ᵀMq̃̇ + sᵀ(τ_d − C(q, q̇)q̇ − g(q) − M q̈_d)
          + (λ2 − αkp)‖q̃‖² + (λ1 − kv)‖q̃̇‖².
    """
    n = model.n
    e, de, t = ca.SX.sym("e", n), ca.SX.sym("de", n), ca.SX.sym("t")
    theta, theta0 = ca.DM(model.theta), ca.DM(model.theta0)
    qd, dqd, ddqd = scenario.trajectory.function(t)
    q, dq = qd + e, dqd + de
    kp, kv, alpha = scenario.kp, scenario.kv, scenario.alpha
    law = AdaptiveLaw(model)
    tau_d = law.control_law(qd, dqd, qd, dqd, ddqd, theta, theta0, kp, kv, alpha)[0]
    m = model.mass_matrix(q, theta, theta0)
    m_dot = model.mass_matrix_dot(q, dq, theta, theta0)
    rest = tau_d - ca.mtimes(model.coriolis(q, dq, theta, theta0), dq)
    rest = rest - model.gravity(q, theta, theta0) - ca.mtimes(m, ddqd)
    s = de + alpha * e
    # coefficients rounded up: a larger coefficient only makes g larger (sound)
    coeff_e = float(np.nextafter(lam2 - alpha * kp, np.inf))
    coeff_de = float(np.nextafter(lam1 - kv, np.inf))
    g = (
        0.5 * ca.dot(de, ca.mtimes(m_dot, de))
        + alpha * ca.dot(de, ca.mtimes(m_dot, e))
        + alpha * ca.dot(de, ca.mtimes(m, de))
        + ca.dot(s, rest)
        + coeff_e * ca.sumsqr(e)
        + coeff_de * ca.sumsqr(de)
    )
    return ca.vertcat(e, de, t), g, ca.sumsqr(dq), ca.vertcat(e, de)


@dataclass
class DecreaseCertificate:
    """The answer for one form of V on the region, with what supports it."""

    form: str
    status: str  # proved, counterexample, undecided
    core_margin: float | None  # g ≤ −core_margin ‖z‖² on the core (proved)
    shell_max: float | None  # sup g ≤ shell_max < 0 on the shell (proved)
    point: dict | None  # the counterexample
    box_left: dict | None  # the box with the largest bound at the budget (undecided)
    boxes: int
    seconds: float
    region: dict
    note: str = ""

    @property
    def label(self) -> str:
        return LABELS[self.status]

    def to_json(self) -> dict:
        return {
            "form": self.form,
            "status": self.status,
            "label": self.label,
            "core_margin": self.core_margin,
            "shell_max": self.shell_max,
            "counterexample": self.point,
            "box_left": self.box_left,
            "boxes": self.boxes,
            "seconds": self.seconds,
            "region": self.region,
            "note": self.note,
        }


def _hessian(x: ca.SX, g: ca.SX, z: ca.SX) -> iv.IntervalFunction:
    """∇²_z g as an interval Function of x, built once for the core and the shell (the same
    Function: both derive it from g, the Panda's costs seconds)."""
    return iv.IntervalFunction(ca.Function("g_hess", [x], [ca.densify(ca.hessian(g, z)[0])]))


def _core_bound(
    fn: iv.IntervalFunction, z: ca.SX, half: np.ndarray, t_max: float, slices: int
) -> float:
    """Upper bound λ⁺ of λmax(∇²_z g) over the core |z| ≤ half and t ∈ [0, t_max]
    (``fn``: :func:`_hessian`)."""
    edges = np.linspace(0.0, t_max, slices + 1)
    lo = np.vstack([np.repeat(-half[:, None], slices, axis=1), edges[None, :-1]])
    hi = np.vstack([np.repeat(half[:, None], slices, axis=1), edges[None, 1:]])
    ((h_lo, h_hi),) = fn((lo, hi))
    k = z.numel()
    # entries of the k×k Hessian per slice: (k*k, slices), column-major as CasADi stores it
    h_lo = h_lo.reshape(k, k, slices, order="F").transpose(2, 1, 0)
    h_hi = h_hi.reshape(k, k, slices, order="F").transpose(2, 1, 0)
    if not (np.isfinite(h_lo).all() and np.isfinite(h_hi).all()):
        return math.inf
    centre = 0.5 * (h_lo + h_hi)
    centre = 0.5 * (centre + np.swapaxes(centre, 1, 2))
    radius = np.nextafter(np.maximum(h_hi - centre, centre - h_lo), np.inf)
    top = functional_upper("lmax", centre) + norm_bound(radius)
    return float(np.max(top))


class _SecondOrder:
    """The second-order Taylor bound of g in z on a box c ± r (t over its interval T):
    g(c + δ, t) = g(c, t) + ∇_z g(c, t)·δ + ½δᵀ∇²_z g(ξ, t)δ with ξ in the box;
    δᵀHδ ≤ Σ d_i δ_i² with d_i = H_ii + Σ_{j≠i}|H_ij| (upper ends over the box; 2|δ_iδ_j| ≤
    δ_i² + δ_j²), and each coordinate's max_{|δ_i| ≤ r_i} (a_i|δ_i| + ½ d_i δ_i²), a_i the
    largest |∂_i g(c, T)|, in closed form. Unlike the centred form it keeps the negative
    curvature, so boxes near the core need not be small."""

    def __init__(self, x: ca.SX, g: ca.SX, z: ca.SX, hessian: iv.IntervalFunction) -> None:
        grad = ca.gradient(g, z)
        self.k = z.numel()
        self.at_centre = iv.IntervalFunction(ca.Function("g_grad", [x], [g, grad]))
        self.hessian = hessian  # :func:`_hessian`

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        k, count = self.k, lo.shape[1]
        c = 0.5 * (lo + hi)
        r = np.nextafter(np.maximum(hi[:k] - c[:k], c[:k] - lo[:k]), np.inf)
        c_lo, c_hi = c.copy(), c.copy()
        c_lo[k:], c_hi[k:] = lo[k:], hi[k:]  # z at the centre, t over the box
        (g_lo, g_hi), (d_lo, d_hi) = self.at_centre((c_lo, c_hi))
        ((h_lo, h_hi),) = self.hessian((lo, hi))
        h_lo = h_lo.reshape(k, k, count, order="F")
        h_hi = h_hi.reshape(k, k, count, order="F")
        off = np.maximum(np.abs(h_lo), np.abs(h_hi))
        idx = np.arange(k)
        off[idx, idx, :] = 0.0
        d = np.nextafter(h_hi[idx, idx, :] + np.sum(off, axis=1), np.inf)
        a = np.maximum(np.abs(d_lo), np.abs(d_hi))
        with np.errstate(divide="ignore", invalid="ignore"):
            inner = (d < 0) & (a <= -d * r)
            term = np.where(inner, a * a / (-2.0 * d), a * r + 0.5 * d * r * r)
        term = np.nextafter(np.nextafter(term, np.inf) * (1 + 1e-12), np.inf)
        total = g_hi[0].copy()
        for row in term:
            total = np.nextafter(total + row, np.inf)
        return np.where(np.isnan(total), np.inf, total)


def certify_decrease(
    scenario: Scenario,
    model: ManipulatorModel,
    lam1: float,
    lam2: float,
    dqd_sup: float,
    *,
    region: Region | None = None,
    de_max: float | None = None,
    budget: int = BUDGET,
    seconds: float = SECONDS,
) -> DecreaseCertificate:
    """(32) for the halved V on the operating region (module docstring); ``dqd_sup``: the
    certified sup‖q̇_d‖ (|q̃̇_i| ≤ ‖q̇‖ + ‖q̇_d‖ ≤ γ̄ + sup‖q̇_d‖ bounds the box of q̃̇)."""
    start = time.monotonic()
    region = region or Region.from_scenario(scenario, model)
    n = model.n
    x, g, dq2, z = decrease_gap(scenario, model, lam1, lam2)
    t_max = phase_range(scenario)
    de_box = (
        region.gamma_bar + dqd_sup if de_max is None else min(de_max, region.gamma_bar + dqd_sup)
    )
    big = np.concatenate([np.full(n, region.e_max), np.full(n, de_box)])
    half = np.concatenate([np.full(n, CORE_E), np.full(n, CORE_DE)])
    desc = {
        "e_box": region.e_max,
        "dq_ball": region.gamma_bar,
        "de_box": float(de_box),
        "phase": [0.0, t_max],
        "theta_tilde": "any (lemma)",
        "lambda": "any λ ≥ 0 (lemma)",
        "core": [float(v) for v in half],
    }
    hessian = _hessian(x, g, z)
    lam_plus = _core_bound(hessian, z, half, t_max, CORE_T_SLICES)
    core_margin = -0.5 * lam_plus if lam_plus < 0 else None
    # shell: 4n slabs over (z, t), z_i ≥ r_i or z_i ≤ −r_i, the rest over the region
    k = 2 * n
    los, his = [], []
    for i in range(k):
        for sign in (1.0, -1.0):
            lo, hi = np.append(-big, 0.0), np.append(big, t_max)
            if sign > 0:
                lo[i] = half[i]
            else:
                hi[i] = -half[i]
            los.append(lo)
            his.append(hi)
    p = ca.SX.sym("p", 0)
    obj = Objective(
        "decrease_32", x, g, p, np.zeros(0), np.append(-big, 0.0), np.append(big, t_max)
    )
    obj.lower, obj.upper = np.array(los).T, np.array(his).T  # the slabs: several start boxes
    speed = iv.IntervalFunction(ca.Function("dq2", [x], [dq2]))
    gbar2 = region.gamma_bar**2

    elapsed = time.monotonic() - start
    if elapsed >= seconds:  # the derivation and the core took the time: no shell search
        return DecreaseCertificate(
            status=UNDECIDED,
            core_margin=core_margin,
            shell_max=None,
            point=None,
            box_left={"bound": math.inf},  # no shell box evaluated: no bound on it
            note=(
                f"shell not searched: deriving g, its Hessian and the core's bound took "
                f"{elapsed:.1f} s of the {seconds:g} s allowed"
            ),
            boxes=0,
            seconds=elapsed,
            region=desc,
            form="halved",
        )
    second = _SecondOrder(x, g, z, hessian)

    def enclose(lo: np.ndarray, hi: np.ndarray) -> tuple:
        upper, proven, value, split = obj.enclose(lo, hi)
        upper = np.minimum(upper, second(lo, hi))
        ((s_lo, _),) = speed((lo, hi))
        outside = s_lo[0] > gbar2
        ((_, c_hi),) = speed(iv.point(0.5 * (lo + hi)))
        centre_out = c_hi[0] > gbar2  # not provably inside A2: no witness
        upper = np.where(outside, -np.inf, upper)
        proven = np.where(centre_out | outside, -np.inf, proven)
        value = np.where(centre_out | outside, -np.inf, value)
        return upper, proven, value, split

    res = search(
        enclose,
        obj,
        rtol=SHELL_RTOL,
        atol=0.0,
        budget=budget,
        deadline=start + seconds,
    )
    elapsed = time.monotonic() - start
    common: dict[str, Any] = {
        "boxes": res.boxes,
        "seconds": elapsed,
        "region": desc,
        "form": "halved",
    }
    if res.proven > 0:
        zc = res.argmax
        point = {"e": list(zc[:n]), "de": list(zc[n:k]), "t": float(zc[k])}
        return DecreaseCertificate(
            status=COUNTEREXAMPLE,
            core_margin=core_margin,
            shell_max=None,
            point=point,
            box_left=None,
            **common,
        )
    if res.converged and res.upper < 0 and core_margin is not None:
        return DecreaseCertificate(
            status=PROVED,
            core_margin=core_margin,
            shell_max=res.upper,
            point=None,
            box_left=None,
            **common,
        )
    note = []
    if core_margin is None:
        note.append(f"core not proved (λ⁺ = {lam_plus:.4g} ≥ 0: a smaller core would decide it)")
    if not (res.converged and res.upper < 0):
        note.append(
            f"shell: sup g ≤ {res.upper:.4g} at the budget ({res.boxes} boxes, "
            f"{elapsed:.1f} s); what would decide it: far more boxes, or mean-value forms of "
            "the differences f(q_d + q̃) − f(q_d) in g, whose enclosures over a slice of the "
            "phase do not shrink with ‖z‖"
        )
    left: dict[str, Any] = {"bound": res.upper}
    if res.top_box is not None:
        b_lo, b_hi = res.top_box
        left.update(lower=[float(v) for v in b_lo], upper=[float(v) for v in b_hi])
        left["centre"] = [float(v) for v in 0.5 * (b_lo + b_hi)]
    return DecreaseCertificate(
        status=UNDECIDED,
        core_margin=core_margin,
        shell_max=None,
        point=None,
        box_left=left,
        note="; ".join(note),
        **common,
    )


__all__ = ["DecreaseCertificate", "certify_decrease", "decrease_gap"]
