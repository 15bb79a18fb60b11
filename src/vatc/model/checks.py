"""Numeric checks of the model properties the proof relies on: P1, P2 and P5 (eqs. (2)-(3), (9)).

Each check evaluates the model's CasADi Functions on a seeded random sample of states and
reports a number (the worst residual seen, or the smallest eigenvalue seen), the tolerance it
is held to and whether it holds, so that a reader sees *how well* a property holds, not only
that it does:

- **P1** (2): N = Ṁ − 2C is skew-symmetric; measured max |N + Nᵀ|.
- **P2** (3): M is symmetric, max |M − Mᵀ|, and positive definite, min λ(M) over the sample.
- **P5** (9): M v + C(q, w) w + g = Φ(v, w, q) θ + Λ(v, w, q, θ0); measured max residual,
  at random θ (so it also exercises Φ away from the true parameters).
- **linearity** in θ: τ(θ1 + θ2) − τ(θ1) − τ(θ2) + τ(0) = 0 for the affine τ(θ) = Φθ + Λ;
  plus the symbolic statement ∂Φ/∂θ ≡ 0 (the model rejects choices of θ where it fails).

Tolerances are relative: ``rtol`` times the largest magnitude of the terms compared, so the
same ``rtol`` works for arms of any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from vatc.errors import VatcInputError
from vatc.model.dynamics import ManipulatorModel

DEFAULT_SAMPLES = 1000
DEFAULT_SEED = 0
DEFAULT_RTOL = 1e-9
# Sampling ranges: angles over a full turn; speeds and accelerations beyond the paper's
# reference (A ω = 2π rad/s, A ω² ≈ 39.5 rad/s²) so the quadratic terms are exercised.
SPEED_RANGE = 10.0
ACCEL_RANGE = 50.0


@dataclass(frozen=True)
class CheckResult:
    """One property measured on a sample.

    ``worst`` is the worst value seen: a residual for ``comparison == "<="`` (holds when
    worst <= tolerance), a lower bound for ``comparison == ">"`` (holds when worst >
    tolerance, e.g. the smallest eigenvalue of M against 0).
    """

    name: str
    measured: str
    worst: float
    tolerance: float
    comparison: str
    holds: bool
    samples: int
    detail: str = ""


@dataclass(frozen=True)
class StateSample:
    """A seeded random sample of states: columns are samples (CasADi's layout)."""

    q: np.ndarray  # (n, N)
    dq: np.ndarray  # (n, N)
    v: np.ndarray  # (n, N)
    theta_a: np.ndarray  # (l, N), random parameter values for P5 / linearity
    theta_b: np.ndarray  # (l, N)


def sample_states(model: ManipulatorModel, samples: int, seed: int) -> StateSample:
    """Random q ∈ [−π, π]ⁿ, q̇ and v uniform in their ranges, θ within ±50 % of the truth."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise VatcInputError("samples", "a positive integer", samples)
    rng = np.random.default_rng(seed)
    n, l = model.n, model.n_theta
    scale = np.where(model.theta != 0, np.abs(model.theta), 1.0).reshape(-1, 1)
    return StateSample(
        q=rng.uniform(-np.pi, np.pi, (n, samples)),
        dq=rng.uniform(-SPEED_RANGE, SPEED_RANGE, (n, samples)),
        v=rng.uniform(-ACCEL_RANGE, ACCEL_RANGE, (n, samples)),
        theta_a=scale * rng.uniform(0.5, 1.5, (l, samples)),
        theta_b=scale * rng.uniform(0.5, 1.5, (l, samples)),
    )


def _mapped(fn: ca.Function, samples: int, *args) -> list[np.ndarray]:
    """Evaluate ``fn`` on all samples at once (columns), constant inputs broadcast."""
    out = fn.map(samples)(*args)
    return [np.array(o) for o in (out if isinstance(out, tuple) else (out,))]


def _blocks(matrix: np.ndarray, n: int) -> np.ndarray:
    """(n, n·N) horizontally stacked matrices -> (N, n, n)."""
    return matrix.reshape(n, -1, n).transpose(1, 0, 2)


def _tolerance(rtol: float, *arrays: np.ndarray) -> float:
    scale = max(float(np.max(np.abs(a))) if a.size else 0.0 for a in arrays)
    return rtol * max(1.0, scale)


def _result(name, measured, worst, tol, samples, detail="", comparison="<=") -> CheckResult:
    holds = worst <= tol if comparison == "<=" else worst > tol  # NaN never holds
    return CheckResult(
        name, measured, float(worst), float(tol), comparison, bool(holds), samples, detail
    )


def check_p1(
    model: ManipulatorModel, sample: StateSample, rtol: float = DEFAULT_RTOL
) -> CheckResult:
    """P1, eq. (2): Ṁ − 2C skew-symmetric; worst |N + Nᵀ| entry."""
    N = sample.q.shape[1]
    th, th0 = model.theta, model.theta0
    (dM,) = _mapped(model.mass_matrix_dot, N, sample.q, sample.dq, th, th0)
    (C,) = _mapped(model.coriolis, N, sample.q, sample.dq, th, th0)
    skew = _blocks(dM - 2 * C, model.n)
    worst = np.max(np.abs(skew + skew.transpose(0, 2, 1)))
    return _result("P1", "max |N + N^T|, N = dM/dt - 2C", worst, _tolerance(rtol, dM, C), N)


def check_p2(
    model: ManipulatorModel, sample: StateSample, rtol: float = DEFAULT_RTOL
) -> list[CheckResult]:
    """P2, eq. (3): M symmetric (worst |M − Mᵀ|) and positive definite (smallest eigenvalue)."""
    N = sample.q.shape[1]
    (M,) = _mapped(model.mass_matrix, N, sample.q, model.theta, model.theta0)
    blocks = _blocks(M, model.n)
    asym = np.max(np.abs(blocks - blocks.transpose(0, 2, 1)))
    eig = np.linalg.eigvalsh(0.5 * (blocks + blocks.transpose(0, 2, 1)))
    lo, hi = float(eig.min()), float(eig.max())
    return [
        _result("P2 symmetric", "max |M - M^T|", asym, _tolerance(rtol, M), N),
        _result(
            "P2 pos. definite",
            "min eigenvalue of M",
            lo,
            0.0,
            N,
            detail=f"eigenvalues seen in [{lo:.6g}, {hi:.6g}]",
            comparison=">",
        ),
    ]


def check_p5(
    model: ManipulatorModel, sample: StateSample, rtol: float = DEFAULT_RTOL
) -> CheckResult:
    """P5, eq. (9): M v + C(q, w) w + g − Φ θ − Λ, worst entry, at random θ."""
    N = sample.q.shape[1]
    q, w, v, th, th0 = sample.q, sample.dq, sample.v, sample.theta_a, model.theta0
    (tau,) = _mapped(model.inverse_dynamics, N, q, w, v, th, th0)
    (phi,) = _mapped(model.regressor, N, v, w, q, th0)
    (lam,) = _mapped(model.known_part, N, v, w, q, th0)
    l = model.n_theta
    phi_theta = np.einsum("nkl,lk->nk", phi.reshape(model.n, N, l), th)
    worst = np.max(np.abs(tau - phi_theta - lam))
    return _result(
        "P5", "max |Mv + C(q,w)w + g - Phi theta - Lambda|", worst, _tolerance(rtol, tau), N
    )


def check_linearity(
    model: ManipulatorModel, sample: StateSample, rtol: float = DEFAULT_RTOL
) -> CheckResult:
    """τ affine in θ: τ(θ1+θ2) − τ(θ1) − τ(θ2) + τ(0); and ∂Φ/∂θ ≡ 0 symbolically."""
    N = sample.q.shape[1]
    q, w, v, th0 = sample.q, sample.dq, sample.v, model.theta0
    a, b = sample.theta_a, sample.theta_b

    def tau(th):
        return _mapped(model.inverse_dynamics, N, q, w, v, th, th0)[0]

    t_ab, t_a, t_b, t_0 = tau(a + b), tau(a), tau(b), tau(np.zeros_like(a))
    worst = np.max(np.abs(t_ab - t_a - t_b + t_0))
    # The symbolic check: the Jacobian of Φ w.r.t. θ is structurally zero (ManipulatorModel
    # already refuses a θ where it is not, so this states it rather than discovers it).
    dphi = ca.jacobian(ca.vec(model.expressions()["Phi"]), model.symbols().theta)
    structural = f"d Phi/d theta: {dphi.nnz()} structural non-zeros"
    return _result(
        "linearity",
        "max |tau(th1+th2) - tau(th1) - tau(th2) + tau(0)|",
        worst,
        _tolerance(rtol, t_ab, t_a, t_b),
        N,
        detail=structural,
    )


def run_checks(
    model: ManipulatorModel,
    samples: int = DEFAULT_SAMPLES,
    seed: int = DEFAULT_SEED,
    rtol: float = DEFAULT_RTOL,
) -> list[CheckResult]:
    """All checks, P1, P2 (two), P5, linearity, on one seeded sample."""
    sample = sample_states(model, samples, seed)
    return [
        check_p1(model, sample, rtol),
        *check_p2(model, sample, rtol),
        check_p5(model, sample, rtol),
        check_linearity(model, sample, rtol),
    ]
