"""The certified decrease (32) (verification/decrease_certificate.py): the lemma that θ̃ and λ
drop out, the core's margin against a V̇ computed independently with numpy, and the three
answers."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vatc.model import model_of
from vatc.verification.decrease_certificate import (
    CORE_DE,
    CORE_E,
    certify_decrease,
    decrease_gap,
    phase_range,
)
from vatc.verification.lyapunov_check import ClosedLoopV


@pytest.fixture(scope="module")
def setup(suggested_result):
    sc = suggested_result.scenario
    model = model_of(sc.model)
    lam1 = suggested_result.conditions["lambda1"].lhs
    lam2 = suggested_result.conditions["lambda2"].lhs
    return sc, model, lam1, lam2, suggested_result.constants.dqd.upper


def _gap_fn(sc, model, lam1, lam2):
    x, g, _, _ = decrease_gap(sc, model, lam1, lam2)
    return ca.Function("g", [x], [g])


def test_lemma_theta_tilde_and_lambda_drop_out(setup):
    """g (no θ̃, no λ, no M⁻¹) equals V̇ − bound of the full CasADi closed loop at any θ̃, t."""
    sc, model, lam1, lam2, _ = setup
    g = _gap_fn(sc, model, lam1, lam2)
    full = ClosedLoopV(sc, model, lam1, lam2, "halved").fn
    printed = ClosedLoopV(sc, model, lam1, lam2, "printed").fn
    rng = np.random.default_rng(3)
    cross = []
    for _ in range(50):
        e, de = rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2)
        tt, t = rng.uniform(-6, 6, 1), rng.uniform(0, 3)  # λ(t) = 20 e^(−t) ≠ 0
        _, vdot, bound, _ = (float(v) for v in full(np.concatenate([e, de, tt]), t))
        want = vdot - bound
        got = float(g(np.concatenate([e, de, [t]])))
        assert abs(got - want) <= 1e-9 * (1 + abs(vdot) + abs(bound))
        _, vdot_p, bound_p, _ = (float(v) for v in printed(np.concatenate([e, de, tt]), t))
        cross.append(abs(vdot_p - bound_p - got))
    assert max(cross) > 1.0  # the printed V keeps θ̃ in V̇ − bound: the lemma is the halved V's


def test_gap_and_its_gradient_vanish_at_the_origin(setup):
    """The core's Taylor argument needs g(0, t) = 0 and ∇_z g(0, t) = 0 (P5 of the model:
    τ_d is the inverse dynamics along the reference)."""
    sc, model, lam1, lam2, _ = setup
    x, g, _, z = decrease_gap(sc, model, lam1, lam2)
    fn = ca.Function("gg", [x], [g, ca.gradient(g, z)])
    for t in np.linspace(0.0, 1.0, 41):
        val, grad = fn(np.array([0, 0, 0, 0, t]))
        assert abs(float(val)) < 1e-9 and np.max(np.abs(np.array(grad))) < 1e-9


def _numpy_vdot_minus_bound(sc, model, lam1, lam2, e, de, tt, t, eps=1e-6):
    """V̇ − (32) by central differences of a numpy V along a numpy closed loop (M⁻¹ by solve)."""
    a = float(sc.trajectory.get("amplitude")[0])
    w = float(sc.trajectory.get("omega"))
    kp, kv, al = sc.kp, sc.kv, sc.alpha
    gam = np.asarray(sc.gamma, float)
    theta = model.theta
    anchor = np.asarray(sc.theta_hat0, float)
    lam = lambda s: 20.0 * np.exp(-s)  # noqa: E731  (the scenario's λ(t) = 20 e^(−t))

    def ref(s):
        qd = a * np.array([np.sin(w * s), np.cos(w * s)])
        dqd = a * w * np.array([np.cos(w * s), -np.sin(w * s)])
        return qd, dqd, -w * w * qd

    def v(x, s):
        e_, de_, tt_ = x[:2], x[2:4], x[4:]
        m = model.M(ref(s)[0] + e_)
        return (
            0.5 * de_ @ m @ de_
            + al * de_ @ m @ e_
            + 0.5 * (kp + al * kv) * e_ @ e_
            + 0.5 * np.sum(tt_**2 / gam)
        )

    def f(x, s):
        e_, de_, tt_ = x[:2], x[2:4], x[4:]
        qd, dqd, ddqd = ref(s)
        q, dq = qd + e_, dqd + de_
        phi = model.Phi(ddqd, dqd, qd)
        tau = model.Lambda(ddqd, dqd, qd) - kp * e_ - kv * de_ + phi @ (theta + tt_)
        ddq = np.linalg.solve(model.M(q), tau - model.C(q, dq) @ dq - model.g(q))
        s_ = de_ + al * e_
        dth = -lam(s) * (theta + tt_ - anchor) - gam * (phi.T @ s_)
        return np.concatenate([de_, ddq - ddqd, dth])

    x = np.concatenate([e, de, tt])
    dx = f(x, t)
    vdot = (v(x + eps * dx, t + eps) - v(x - eps * dx, t - eps)) / (2 * eps)
    d = anchor - theta
    bound = -lam1 * de @ de - lam2 * e @ e - lam(t) * np.sum(tt * tt / gam)
    bound += lam(t) * np.sum(tt * d / gam)
    return vdot - bound, vdot


@pytest.fixture(scope="module")
def certificate(setup):
    sc, model, lam1, lam2, dqd = setup
    return certify_decrease(sc, model, lam1, lam2, dqd, budget=20_000, seconds=30.0)


def test_paper_suggested_core_proved_region_undecided(certificate, setup):
    c = certificate
    assert c.core_margin is not None and c.core_margin > 100  # g ≤ −margin ‖z‖² on the core
    assert c.status == "undecided" and c.label == "undecided"  # the shell is not decided
    assert c.box_left is not None and c.box_left["bound"] > 0 and "budget" in c.note
    doc = c.to_json()
    assert doc["label"] == "undecided" and doc["region"]["phase"] == [0.0, 1.0]
    assert phase_range(setup[0]) == pytest.approx(1.0)


def test_core_margin_against_an_independent_numpy_vdot(certificate, setup):
    """Inside the proved core, at any θ̃ and t (λ ≠ 0), V̇ − (32) ≤ −margin‖z‖² (numpy V̇)."""
    sc, model, lam1, lam2, _ = setup
    rng = np.random.default_rng(7)
    worst = -np.inf
    for _ in range(300):
        e = rng.uniform(-CORE_E, CORE_E, 2)
        de = rng.uniform(-CORE_DE, CORE_DE, 2)
        if rng.uniform() < 0.3:  # also the faces of the core
            e[rng.integers(2)] = CORE_E * rng.choice([-1, 1])
        tt = rng.uniform(-6, 6, 1)
        t = rng.uniform(0, 10)
        gap, vdot = _numpy_vdot_minus_bound(sc, model, lam1, lam2, e, de, tt, t)
        z2 = e @ e + de @ de
        worst = max(worst, (gap + 1e-6 * (1 + abs(vdot))) / z2)
    assert worst <= -certificate.core_margin  # the certified margin holds at every sample
    assert worst < 0


def test_a_wrong_rate_gives_a_counterexample(setup):
    """With λ1 = 1e5 (far above kv) (32) is false near the origin: the search says so, at a
    point where the numpy V̇ really exceeds the bound."""
    sc, model, _, lam2, dqd = setup
    c = certify_decrease(sc, model, 1e5, lam2, dqd, budget=20_000, seconds=30.0)
    assert c.status == "counterexample" and c.label == "counterexample" and c.point
    e, de, t = np.array(c.point["e"]), np.array(c.point["de"]), c.point["t"]
    gap, _ = _numpy_vdot_minus_bound(sc, model, 1e5, lam2, e, de, np.array([0.7]), t)
    assert gap > 0


def test_no_time_left_for_the_shell_is_undecided_with_the_core(certificate, setup):
    """A time allowance the derivation alone uses up: no shell box evaluated, undecided,
    the core's margin still the one computed with time to spare (the same bound)."""
    sc, model, lam1, lam2, dqd = setup
    c = certify_decrease(sc, model, lam1, lam2, dqd, budget=20_000, seconds=0.0)
    assert c.status == "undecided" and c.boxes == 0 and "shell not searched" in c.note
    assert c.core_margin == certificate.core_margin and c.box_left == {"bound": np.inf}
