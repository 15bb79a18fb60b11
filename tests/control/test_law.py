"""The control law (11) and update law (12)/(28) against the model's own quantities."""

from __future__ import annotations

import numpy as np
import pytest

from vatc.control import AdaptiveLaw, LambdaSchedule, Trajectory
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm

ARMS = {
    "paper": paper_arm("hanging"),
    "paper-upright": paper_arm("upright"),
    "three-links": ArmDescription(
        links=(Link.uniform_rod(2.0, 0.8), Link(1.5, 0.6, 0.25, 0.04), Link.uniform_rod(0.7, 0.5)),
        angles="relative",
        gravity_angle=0.4,
        unknown=("m2", "I3"),
    ),
}


@pytest.fixture(scope="module", params=list(ARMS), ids=list(ARMS))
def law(request):
    return AdaptiveLaw(ManipulatorModel(ARMS[request.param]))


def _reference(n, seed):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-3, 3, n),
        rng.uniform(-20, 20, n),
    )


def test_exact_estimate_zero_error_is_inverse_dynamics(law):
    """(14) with θ̃ = 0, q̃ = 0: τ = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + g(q_d)."""
    model = law.model
    for seed in range(5):
        q_ref, dq_ref, ddq_ref = _reference(model.n, seed)
        tau, e, de, s = law.control_law(
            q_ref, dq_ref, q_ref, dq_ref, ddq_ref, model.theta, model.theta0, 100.0, 100.0, 8.0
        )
        np.testing.assert_allclose(
            np.array(tau).ravel(), model.tau(q_ref, dq_ref, ddq_ref), rtol=1e-12, atol=1e-10
        )
        assert np.all(np.array(e) == 0) and np.all(np.array(de) == 0) and np.all(np.array(s) == 0)


def test_control_law_is_equation_14(law):
    """τ = τ_id(q_d) − kp q̃ − kv q̃̇ + Φ_d θ̃, and s = q̃̇ + α q̃."""
    model = law.model
    rng = np.random.default_rng(42)
    kp, kv, alpha = 90.0, 70.0, 5.0
    for seed in range(5):
        q_ref, dq_ref, ddq_ref = _reference(model.n, seed)
        e, de = rng.normal(0, 0.2, model.n), rng.normal(0, 0.5, model.n)
        theta_hat = model.theta * rng.uniform(0.5, 1.5, model.n_theta)
        tau, e_out, de_out, s = law.control_law(
            q_ref + e, dq_ref + de, q_ref, dq_ref, ddq_ref, theta_hat, model.theta0, kp, kv, alpha
        )
        phi_d = model.Phi(ddq_ref, dq_ref, q_ref)
        expected = (
            model.tau(q_ref, dq_ref, ddq_ref) - kp * e - kv * de + phi_d @ (theta_hat - model.theta)
        )
        np.testing.assert_allclose(np.array(tau).ravel(), expected, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(np.array(e_out).ravel(), e, atol=1e-14)
        np.testing.assert_allclose(np.array(s).ravel(), de + alpha * e, atol=1e-13)


def _update(law, t, q, dq, ref, theta_hat, anchor, alpha, gamma, schedule):
    a, b, p = schedule.coefficients()
    out = law.update_law(t, q, dq, *ref, theta_hat, anchor, law.model.theta0, alpha, gamma, a, b, p)
    return np.array(out[0]).ravel(), float(out[1])


def test_update_law_without_lambda_is_gradient(law):
    """λ = 0: θ̂̇ = −Γ Φ_dᵀ s (the traditional law, Remark 1)."""
    model = law.model
    rng = np.random.default_rng(7)
    gamma = rng.uniform(0.5, 3.0, model.n_theta)
    alpha = 8.0
    for seed in range(5):
        ref = _reference(model.n, seed)
        q, dq = ref[0] + rng.normal(0, 0.3, model.n), ref[1] + rng.normal(0, 0.3, model.n)
        theta_hat = rng.uniform(0, 5, model.n_theta)
        dtheta, lam = _update(
            law, 2.0, q, dq, ref, theta_hat, theta_hat * 0.3, alpha, gamma, LambdaSchedule.none()
        )
        s = (dq - ref[1]) + alpha * (q - ref[0])
        expected = -gamma * (model.Phi(ref[2], ref[1], ref[0]).T @ s)
        assert lam == 0.0
        np.testing.assert_allclose(dtheta, expected, rtol=1e-12, atol=1e-10)


def test_update_law_leaks_to_the_anchor(law):
    """(28): θ̂̇ = −λ(t)(θ̂ − θ̂(0)) − Γ Φ_dᵀ s with the paper's λ(t) = 20 e^(−t)."""
    model = law.model
    rng = np.random.default_rng(8)
    schedule = LambdaSchedule.exponential(20.0, 1.0)
    gamma = np.full(model.n_theta, 2.0)
    ref = _reference(model.n, 3)
    q, dq = ref[0] + 0.1, ref[1] - 0.2
    theta_hat, anchor = rng.uniform(0, 5, model.n_theta), rng.uniform(0, 5, model.n_theta)
    for t in (0.0, 0.5, 3.0):
        dtheta, lam = _update(law, t, q, dq, ref, theta_hat, anchor, 8.0, gamma, schedule)
        s = (dq - ref[1]) + 8.0 * (q - ref[0])
        gradient = -gamma * (model.Phi(ref[2], ref[1], ref[0]).T @ s)
        assert lam == pytest.approx(20.0 * np.exp(-t), rel=1e-14)
        np.testing.assert_allclose(
            dtheta, -lam * (theta_hat - anchor) + gradient, rtol=1e-12, atol=1e-10
        )


def test_paper_reference_feeds_the_law():
    """The trajectory Function's outputs plug into the law (shapes and values)."""
    model = ManipulatorModel(paper_arm())
    law = AdaptiveLaw(model)
    q_ref, dq_ref, ddq_ref = Trajectory.sine_cosine(1.0, 2 * np.pi).evaluate(0.25)
    tau, *_ = law.control_law(
        q_ref, dq_ref, q_ref, dq_ref, ddq_ref, model.theta, model.theta0, 100, 100, 8
    )
    np.testing.assert_allclose(
        np.array(tau).ravel(), model.tau(q_ref, dq_ref, ddq_ref), rtol=1e-12, atol=1e-10
    )
