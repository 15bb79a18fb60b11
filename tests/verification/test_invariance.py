"""V(t) along the reference run against the comparison bound, and A2."""

from __future__ import annotations

import numpy as np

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
