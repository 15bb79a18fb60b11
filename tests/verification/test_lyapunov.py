"""V of (24) along the closed loop: V̇ against a hand-derived identity, and the (32) findings."""

from __future__ import annotations

import numpy as np
import pytest

from vatc.model import ManipulatorModel
from vatc.scenarios import load_scenario
from vatc.verification.lyapunov_check import ClosedLoopV


def _vdot_by_hand(sc, model, e, de, tt, t):
    """V̇ of the halved V from (15) and P1 (derivation in docs/verification.md)."""
    qd, dqd, ddqd = sc.trajectory.evaluate(t)
    q, dq = qd + e, dqd + de
    M, C = model.M(q), model.C(q, dq)
    H = (model.M(qd) - M) @ ddqd + model.g(qd) - model.g(q) + (model.C(qd, dqd) - C) @ dqd
    a, kp, kv = sc.alpha, sc.kp, sc.kv
    s = de + a * e
    lam = sc.lambda_schedule(t)
    gi = 1 / np.asarray(sc.gamma)
    d = np.asarray(sc.theta_hat0) - model.theta
    vq = a * de @ C @ e + a * de @ M @ de - kv * de @ de - a * kp * e @ e + s @ H
    vth = -lam * np.sum(gi * tt * tt) + lam * np.sum(gi * tt * d)
    phi_d = model.Phi(ddqd, dqd, qd)
    cross = -tt @ phi_d.T @ s  # left over in the printed V (erratum 2)
    return vq + vth, vq + 2 * vth + cross


@pytest.mark.parametrize("name", ["paper", "paper-suggested"])
def test_vdot_matches_the_hand_derivation(name):
    sc = load_scenario(name)
    model = ManipulatorModel(sc.model)
    rng = np.random.default_rng(3)
    forms = {f: ClosedLoopV(sc, model, 0.0, 0.0, f) for f in ("halved", "printed")}
    for _ in range(20):
        e, de, tt = rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 1)
        t = rng.uniform(0, 10)
        halved, printed = _vdot_by_hand(sc, model, e, de, tt, t)
        x = np.concatenate([e, de, tt])
        got_h = float(forms["halved"].fn(x, t)[1])
        got_p = float(forms["printed"].fn(x, t)[1])
        assert got_h == pytest.approx(halved, rel=1e-9, abs=1e-8)
        assert got_p == pytest.approx(printed, rel=1e-9, abs=1e-8)


def test_printed_v_has_a_counterexample_halved_has_none(suggested_result):
    lyap = suggested_result.lyapunov
    assert suggested_result.holds  # a region where the conditions hold
    p, h = lyap["printed"], lyap["halved"]
    assert p.counterexample and p.worst.violation > 1.0
    assert not h.counterexample
    # the worst point is a genuine point of the region: ‖q̇‖ ≤ γ̄
    sc = suggested_result.scenario
    _, dqd, _ = sc.trajectory.evaluate(p.worst.t)
    assert np.linalg.norm(dqd + np.array(p.worst.de)) <= sc.gamma_bar * (1 + 1e-9)
    # positive definite with the suggested gains (certified by (16)); indefinite with the paper's
    assert h.v_min_ratio > 0


def test_paper_gains_make_v_indefinite(paper_result):
    assert paper_result.lyapunov["halved"].v_min_ratio < 0
    assert not paper_result.conditions["16"].holds
