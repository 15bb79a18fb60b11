"""The monolithic closed loop (CVODES) against closed forms and independent integrations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vatc.control import LambdaSchedule
from vatc.model import ManipulatorModel
from vatc.scenarios import PlantDeviation, load_scenario
from vatc.simulation import monolithic
from vatc.simulation.monolithic import MeasurementNoise, closed_loop, simulate

ARRAYS = ("time", "q", "dq", "q_ref", "dq_ref", "ddq_ref", "e", "tau", "theta_hat", "lam")


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def paper_2s(paper):
    return paper.replace(horizon=2.0)


@pytest.fixture(scope="module")
def variant_2s(paper_2s):
    return simulate(paper_2s)


def test_shapes_on_uniform_grid(variant_2s):
    r = variant_2s
    assert r.time.shape == (2001,) and r.time[-1] == pytest.approx(2.0)
    for name in ("q", "dq", "q_ref", "dq_ref", "ddq_ref", "e", "tau"):
        assert getattr(r, name).shape == (2001, 2)
    assert r.theta_hat.shape == (2001, 1) and r.lam.shape == (2001,)
    assert r.diverged_at is None and r.divergence_reason == ""
    np.testing.assert_allclose(r.lam, 20 * np.exp(-r.time), rtol=1e-14)
    np.testing.assert_allclose(r.e, r.q - r.q_ref, atol=1e-15)


@pytest.mark.parametrize("schedule", [None, LambdaSchedule.none()])
def test_exact_tracking_from_exact_start(paper_2s, schedule):
    """θ̂(0) = θ and q̃(0) = q̃̇(0) = 0: tracking is exact to the integrator tolerance."""
    qd, dqd, _ = paper_2s.trajectory.evaluate(0.0)
    sc = paper_2s.replace(q0=tuple(qd), dq0=tuple(dqd), theta_hat0=(10.0,))
    r = simulate(sc, lambda_schedule=schedule)
    assert np.max(np.abs(r.e)) < 1e-8
    assert np.max(np.abs(r.theta_hat - 10.0)) < 1e-6  # Γ Φ_dᵀ s amplifies q̃ by ~10²


def test_zero_coefficient_variant_is_traditional_bit_for_bit(paper_2s):
    a = simulate(paper_2s, lambda_schedule=LambdaSchedule.exponential(0.0, 1.0))
    b = simulate(paper_2s, lambda_schedule=LambdaSchedule.none())
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_cvodes_agrees_with_independent_integrator(paper_2s, variant_2s):
    """scipy's DOP853 on the same right-hand side, one call over the whole interval."""
    loop = closed_loop(paper_2s)
    p = loop.parameters(paper_2s)
    zero = np.zeros(2)

    def f(t, x):
        return np.asarray(loop.rhs(t, x, zero, p)).ravel()

    x0 = np.concatenate([paper_2s.q0, paper_2s.dq0, paper_2s.theta_hat0])
    t_eval = variant_2s.time[::50]
    sol = solve_ivp(f, (0, 2.0), x0, method="DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-12)
    x = np.hstack([variant_2s.q, variant_2s.dq, variant_2s.theta_hat])[::50]
    np.testing.assert_allclose(sol.y.T, x, atol=1e-6)


def test_update_law_matches_integral_form_12(paper_2s, variant_2s):
    """(28) integrated by CVODES equals the printed integral (12) (with s = q̃̇ + α q̃)."""
    r, sc = variant_2s, paper_2s
    model = ManipulatorModel(sc.model)
    phi = np.array(
        [model.Phi(r.ddq_ref[k], r.dq_ref[k], r.q_ref[k])[:, 0] for k in range(len(r.time))]
    )
    s = (r.dq - r.dq_ref) + sc.alpha * r.e
    g = np.sum(phi * s, axis=1)  # Φ_dᵀ s
    big_l = 20 * (1 - np.exp(-r.time))  # ∫_0^t λ
    # θ̂(t) = θ̂(0) − Γ ∫_0^t exp(−(L(t) − L(ζ))) Φ_dᵀ s dζ, θ̂(0) the anchor
    for k in (500, 1000, 2000):
        w = np.exp(-(big_l[k] - big_l[: k + 1])) * g[: k + 1]
        integral = np.sum(0.5 * (w[1:] + w[:-1])) * sc.step
        expected = 7.0 - sc.gamma[0] * integral
        assert r.theta_hat[k, 0] == pytest.approx(expected, abs=2e-3)


def test_plant_uses_true_parameters_and_disturbance(paper_2s):
    """M_p q̈ + C_p q̇ + g_p = τ + d along the run, with the plant's m1 = 1.1 (not the model's)."""
    plant = PlantDeviation(
        parameters={"m1": 1.1}, disturbance_amplitude=(5.0, -3.0), disturbance_omega=3.0
    )
    sc = paper_2s.replace(plant=plant)
    r = simulate(sc)
    v = r.dq
    ddq = (-v[4:] + 8 * v[3:-1] - 8 * v[1:-3] + v[:-4]) / (12 * sc.step)  # O(h⁴) differences
    k = slice(2, -2)
    d = np.array([5.0, -3.0]) * np.sin(3.0 * r.time[k])[:, None]
    true_plant = ManipulatorModel(sc.plant_model())
    nominal = ManipulatorModel(sc.model)
    for model, should_match in ((true_plant, True), (nominal, False)):
        lhs = np.array([model.tau(q, dq, a) for q, dq, a in zip(r.q[k], r.dq[k], ddq, strict=True)])
        residual = np.max(np.abs(lhs - (r.tau[k] + d)))
        assert bool(residual < 1e-2) is should_match, residual


def test_noise_is_held_over_each_step(paper):
    """Each recorded step is one integration with the step's noise sample held (u = n_k)."""
    sc = paper.replace(horizon=0.3)
    noise = MeasurementNoise(std=0.05, seed=3)
    r = simulate(sc, noise=noise)
    again = simulate(sc, noise=noise)
    assert np.array_equal(r.q, again.q)  # seeded: reproducible
    n_k = noise.sequence(len(r.time), 2)
    loop = closed_loop(sc)
    p = loop.parameters(sc)
    x = np.hstack([r.q, r.dq, r.theta_hat])
    for k in (0, 17, 250):
        t0, u = r.time[k], n_k[k]
        sol = solve_ivp(
            lambda t, y, u=u: np.asarray(loop.rhs(t, y, u, p)).ravel(),
            (t0, t0 + sc.step),
            x[k],
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        np.testing.assert_allclose(sol.y[:, -1], x[k + 1], atol=1e-8)
    # the controller sees q̇ + n: τ differs from the noise-free law by −kv n exactly
    tau_clean = np.array(
        [np.asarray(loop.outputs(r.time[k], x[k], np.zeros(2), p)[4]).ravel() for k in range(5)]
    )
    np.testing.assert_allclose(r.tau[:5] - tau_clean, -sc.kv * n_k[:5], atol=1e-9)


def test_divergence_stops_with_time_and_keeps_records():
    sc = load_scenario("paper-literal").replace(kp=0.01, kv=0.01)
    r = simulate(sc)
    assert r.diverged and 2.5 < r.diverged_at < 2.6
    assert "10·γ̄" in r.divergence_reason
    assert r.time[-1] == pytest.approx(r.diverged_at)
    assert len(r.time) == len(r.q) == len(r.theta_hat) == len(r.tau)
    assert r.max_speed() > 10 * sc.gamma_bar


def test_integrator_failure_keeps_the_steps_before(paper, monkeypatch):
    """A CVODES failure inside a chunk: the chunk is halved down to the failing step, and
    every step before it is kept."""
    real = monolithic._Integration.call
    calls = []

    def failing(run, k, count):
        calls.append((k, count))
        if (k + count) * run.step > 0.2505:
            return 0, "CVODES: simulated failure"
        return real(run, k, count)

    monkeypatch.setattr(monolithic._Integration, "call", failing)
    r = simulate(paper.replace(horizon=1.0))
    assert r.time[-1] == pytest.approx(0.25)
    assert r.diverged_at == pytest.approx(0.251)
    assert "simulated failure" in r.divergence_reason
    assert calls[-1] == (250, 1)  # the single failing step, found by halving
    assert len(calls) < 40  # halving, not step by step


def test_chunks_grow_inside_the_operating_bound_only(paper):
    """Inside ‖q̇‖ ≤ γ̄ the chunks double up to MAX_CHUNK_SECONDS; after a chunk that left it
    the next is FIRST_CHUNK_SECONDS again, so a diverging run is never integrated far past its
    divergence."""
    seen = []
    real = monolithic._Integration.call

    def recording(run, k, count):
        seen.append((k, count))
        return real(run, k, count)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(monolithic._Integration, "call", recording)
        simulate(paper.replace(horizon=5.0))
        calm = [count for _, count in seen]
        seen.clear()
        fast = simulate(paper.replace(horizon=5.0, gamma_bar=11.0))  # peaks at 14.3 > γ̄
    assert calm == [100, 200, 400, 800, 1600, 1900]  # 0.1 s doubling, then the rest
    speed = fast.dq_norm
    outside = 0
    for (k, count), (_, following) in zip(seen[:-1], seen[1:], strict=True):
        left = speed[k + 1 : k + 1 + count].max() > 11.0
        outside += left
        rest = 5000 - (k + count)
        assert following == min(100 if left else min(2 * count, 2000), rest)
    assert outside == 1 and seen[3] == (700, 100)


def test_sigma_modification_leaks_to_zero(paper_2s):
    """σ-modification: with Γ → 0 the estimate decays as θ̂(0) e^(−σ t)."""
    r = simulate(paper_2s.replace(gamma=(1e-12,)), lambda_schedule=LambdaSchedule.sigma(0.5))
    np.testing.assert_allclose(r.theta_hat[:, 0], 7.0 * np.exp(-0.5 * r.time), rtol=1e-7)
    assert math.isclose(r.lam[0], 0.5)


def test_column_function_equals_casadi_pointwise(paper):
    """The numpy evaluation of the loop's Functions against CasADi's own, point by point."""
    from vatc.simulation.vectorized import ColumnFunction

    loop = closed_loop(paper)
    p = loop.parameters(paper)
    rng = np.random.default_rng(5)
    m = 40
    t = rng.uniform(0, 10, (m, 1))
    x = rng.normal(0, 2, (m, 5))
    u = rng.normal(0, 0.1, (m, 2))
    for f in (loop.outputs, loop.rhs):
        columns = ColumnFunction(f)(t, x, u, p)
        for j in range(m):
            expected = f(t[j], x[j], u[j], p)
            expected = expected if isinstance(expected, (list, tuple)) else [expected]
            for got, want in zip(columns, expected, strict=True):
                np.testing.assert_allclose(got[j], want.full().ravel(), rtol=1e-14, atol=1e-14)


def test_outputs_without_the_column_function_are_the_same(paper_2s, variant_2s, monkeypatch):
    """The fallback (CasADi map in blocks) gives the same records."""
    monkeypatch.setattr(monolithic, "_column_outputs", lambda loop: None)
    r = simulate(paper_2s)
    for name in ("q_ref", "dq_ref", "ddq_ref", "e", "tau", "lam"):
        np.testing.assert_allclose(getattr(r, name), getattr(variant_2s, name), rtol=1e-13)
    assert np.array_equal(r.q, variant_2s.q)


def test_column_function_refuses_what_it_cannot_run():
    import casadi as ca

    from vatc.simulation.vectorized import ColumnFunction, UnsupportedOperation

    x = ca.SX.sym("x")
    with pytest.raises(UnsupportedOperation):
        ColumnFunction(ca.Function("f", [x], [ca.erf(x)]))
    with pytest.raises(UnsupportedOperation):
        ColumnFunction(ca.Function("g", [ca.MX.sym("y")], [ca.MX(1)]))
