"""V(t) along the reference run against the comparison bound, and A2."""

from __future__ import annotations

import numpy as np
import pytest

from vatc.verification.invariance import comparison_bound, epsilon2


def test_comparison_bound_closed_forms():
    t = np.linspace(0, 5, 50001)
    # λ ≡ 0: V(t) ≤ V(0)
    assert np.allclose(comparison_bound(t, 3.0, np.zeros_like(t), 0.7, 2.0), 3.0)
    # λ ≡ 1, μ1 = 2: μ = 1, W' = −W + r, W(0) = V0: W = r + (V0 − r) e^{−t}
    w = comparison_bound(t, 3.0, np.ones_like(t), 2.0, 0.5)
    assert np.allclose(w, 0.5 + 2.5 * np.exp(-t), rtol=1e-7)


def test_epsilon2_bounds_va():
    rng = np.random.default_rng(0)
    kp, kv, a, lam = 100.0, 50.0, 3.0, 2.0
    eps = epsilon2(kp, kv, a, lam)
    for _ in range(100):
        e, de = rng.standard_normal(2), rng.standard_normal(2)
        # the worst M with λM{M} = lam is lam·I for the bound's terms
        va = 0.5 * lam * de @ de + a * lam * abs(de @ e) + 0.5 * (kp + a * kv) * e @ e
        assert va <= eps * (e @ e + de @ de) * (1 + 1e-12)


def test_suggested_run_stays_within_the_bound(suggested_result):
    inv = suggested_result.invariance
    assert inv.premises_hold
    assert inv.first_bound_violation is None
    assert inv.first_a2_violation is None and inv.dq_max <= inv.gamma_bar
    assert inv.diverged_at is None


def test_paper_run_is_reported(paper_result):
    inv = paper_result.invariance
    assert not inv.premises_hold
    assert inv.samples == 10001 and inv.v0 > 0


def test_v_is_taken_on_the_true_plant():
    # study-m1-error: the plant's m1 is 1.1 kg, the model's 1 kg. V(0) of the check must be
    # ½ q̃̇ᵀM q̃̇ + α q̃̇ᵀM q̃ + … with the plant's M, which the closed form gives directly.
    from vatc.scenarios import load_scenario
    from vatc.verification.invariance import check_invariance

    sc = load_scenario("study-m1-error").replace(horizon=0.01, step=0.001)
    inv = check_invariance(sc, 1.0, 1.0, 21.0)
    q = np.array(sc.q0)
    qd, dqd, _ = sc.trajectory.evaluate(0.0)
    e, de = q - qd, np.array(sc.dq0) - dqd
    m1, m2, c = 1.1, 10.0, np.cos(q[1] - q[0])  # M of docs/errata.md with l1 = l2 = 1, m1 = 1.1
    M = np.array([[m1 + m2, m2 * c], [m2 * c, m2]])
    tt = sc.theta_hat0[0] - 10.0
    v0 = (0.5 * de @ M @ de + sc.alpha * de @ M @ e + 0.5 * (sc.kp + sc.alpha * sc.kv) * e @ e
          + 0.5 * tt**2 / sc.gamma[0])  # fmt: skip
    assert inv.v0 == pytest.approx(v0, rel=1e-12)
