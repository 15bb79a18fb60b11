"""The fmpy master: ordering, V of (24), convergence to the CVODES reference, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.control import AdaptiveLaw
from vatc.cosim.master import Master, common_grid
from vatc.cosim.traces import arm_points
from vatc.model import ArmDescription, Link, ManipulatorModel
from vatc.simulation.monolithic import simulate


@pytest.fixture(scope="module")
def reference(paper):
    return simulate(paper)


def _run(scenario, fmus, on_chunk=None, **kw):
    with Master(scenario, fmus.controller, fmus.plant, **kw) as m:
        return m.run(progress=False, on_chunk=on_chunk)


def _max_dq(result, reference, h_ref):
    k, kr = common_grid(len(result.time), result.step, h_ref)
    np.testing.assert_allclose(result.time[k], reference.time[kr], atol=1e-12)
    return float(np.max(np.abs(result.q[k] - reference.q[kr])))


@pytest.fixture(scope="module")
def run_1ms(paper, fmus):
    return _run(paper, fmus)


def test_first_exchange_is_without_delay(paper, run_1ms):
    """τ(0) is the law (11) at q(0), q̇(0), q_d(0), θ̂(0): plant first, then the controller."""
    model = ManipulatorModel(paper.model)
    qd, dqd, ddqd = paper.trajectory.evaluate(0.0)
    tau, e, _, s = AdaptiveLaw(model).control_law(
        paper.q0, paper.dq0, qd, dqd, ddqd, paper.theta_hat0, model.theta0,
        paper.kp, paper.kv, paper.alpha,
    )  # fmt: skip
    np.testing.assert_allclose(run_1ms.q[0], paper.q0)
    np.testing.assert_allclose(run_1ms.tau[0], np.array(tau).ravel(), rtol=1e-12)
    np.testing.assert_allclose(run_1ms.e[0], np.array(e).ravel(), rtol=1e-12)
    np.testing.assert_allclose(run_1ms.s[0], np.array(s).ravel(), rtol=1e-12)
    assert run_1ms.lam[0] == pytest.approx(20.0)
    assert run_1ms.lam[-1] == pytest.approx(20.0 * math.exp(-10.0), rel=1e-9)


def test_lyapunov_trace_is_the_halved_v_of_24(paper, run_1ms):
    """V(0) by hand with the closed-form M of the paper arm (point masses at the tips,
    l1 = l2 = 1): M = [[m1 + m2, m2 c], [m2 c, m2]], c = cos(q2 − q1)."""
    m1, m2 = 1.0, 10.0
    q = np.array(paper.q0)
    c = math.cos(q[1] - q[0])
    M = np.array([[m1 + m2, m2 * c], [m2 * c, m2]])
    e = q - np.array([0.0, 1.0])  # q_d(0) = (A sin 0, A cos 0)
    de = np.zeros(2) - np.array([2 * math.pi, 0.0])  # q̇_d(0) = (A ω, 0)
    theta_tilde = paper.theta_hat0[0] - m2
    v = (
        0.5 * de @ M @ de
        + paper.alpha * de @ M @ e
        + 0.5 * (paper.kp + paper.alpha * paper.kv) * e @ e
        + 0.5 * theta_tilde**2 / paper.gamma[0]
    )
    assert run_1ms.V[0] == pytest.approx(v, rel=1e-12)
    assert run_1ms.V[-1] < 1e-2 * run_1ms.V[0]
    np.testing.assert_allclose(run_1ms.dq_norm, np.linalg.norm(run_1ms.dq, axis=1))
    np.testing.assert_array_equal(run_1ms.theta, [10.0])


def test_converges_to_the_cvodes_reference(paper, fmus, reference, run_1ms):
    """Sampled q, held τ: first order in H; 0.1 ms is within 3e-3 rad over the whole 10 s."""
    assert run_1ms.steps == 10_000 and run_1ms.fault is None
    fine = _run(paper, fmus, step=1e-4)
    assert fine.steps == 100_000 and fine.fault is None
    err_1, err_01 = _max_dq(run_1ms, reference, paper.step), _max_dq(fine, reference, paper.step)
    assert err_01 < 3e-3
    order = math.log10(err_1 / err_01)  # a decade of H
    assert 0.8 < order < 1.2
    k, kr = common_grid(len(fine.time), fine.step, paper.step)
    assert np.max(np.abs(fine.theta_hat[k] - reference.theta_hat[kr])) < 0.2


def test_nan_input_stops_with_the_fmus_message(paper, fmus):
    """A NaN q_d from t = 0.5 s: the controller's fmi2SetReal fails; rows before are kept."""
    sc = paper.replace(horizon=1.0)
    f = sc.trajectory.function

    def broken(t):
        q, dq, ddq = (np.array(x) for x in f(t))
        q[0, t[0] >= 0.5 - 1e-12] = np.nan
        return q, dq, ddq

    result = _run(sc, fmus, reference=broken)
    fault = result.fault
    assert fault is not None
    assert (fault.source, fault.call, fault.status) == ("controller", "fmi2SetReal", "fmi2Error")
    assert fault.time == pytest.approx(0.5)
    assert "q_ref[1]" in fault.message and "not finite" in fault.message
    assert len(result.time) == 500 and result.time[-1] == pytest.approx(0.499)
    assert np.isfinite(result.q).all() and np.isfinite(result.V).all()


def test_ctrl_c_keeps_the_traces(paper, fmus):
    sc = paper.replace(horizon=3.0)

    def interrupt(rows, k0, k1):
        raise KeyboardInterrupt

    result = _run(sc, fmus, on_chunk=interrupt)
    assert result.fault is not None and result.fault.status == "interrupted"
    assert 999 <= len(result.time) <= 1000
    assert "interrupted (Ctrl-C)" in str(result.fault)


def test_arm_forward_kinematics():
    """Joint positions by hand, y pointing down on screen (gravity)."""
    hanging = ManipulatorModel(
        ArmDescription(links=(Link.point_mass_at_tip(1.0, 1.0), Link.point_mass_at_tip(1.0, 0.5)))
    )
    pts = arm_points(hanging, np.array([[0.0, 0.0], [math.pi / 2, math.pi / 2]]))
    np.testing.assert_allclose(pts[0], [[0, 0], [0, 1], [0, 1.5]], atol=1e-12)
    np.testing.assert_allclose(pts[1], [[0, 0], [1, 0], [1.5, 0]], atol=1e-12)
    upright = ManipulatorModel(
        ArmDescription(
            links=(Link.point_mass_at_tip(1.0, 1.0), Link.point_mass_at_tip(1.0, 0.5)),
            gravity_angle=math.pi,
        )
    )
    np.testing.assert_allclose(arm_points(upright, [[0.0, 0.0]])[0, 2], [0, -1.5], atol=1e-12)
    relative = ManipulatorModel(
        ArmDescription(
            links=(Link.point_mass_at_tip(1.0, 1.0), Link.point_mass_at_tip(1.0, 1.0)),
            angles="relative",
        )
    )
    p = arm_points(relative, [[math.pi / 2, -math.pi / 2]])[0]
    np.testing.assert_allclose(p, [[0, 0], [1, 0], [1, 1]], atol=1e-12)


def test_result_theta_is_the_runs_own_copy(paper, run_1ms):
    from vatc.model import model_of

    shared = model_of(paper.plant_model()).theta
    assert not np.shares_memory(run_1ms.theta, shared)
    run_1ms.theta[0] = 99.0  # a caller may change its result ...
    try:
        assert shared[0] == 10.0  # ... and not the model every other run shares
    finally:
        run_1ms.theta[0] = 10.0


def test_jacobi_order_uses_the_values_of_the_previous_exchange(paper, fmus):
    """τ(t_k), k ≥ 1, is the law (11) at q(t_{k−1}), q̇(t_{k−1}) with q_d(t_k), θ̂(t_k); τ(0)
    is the Gauss–Seidel one (consistent initialisation)."""
    sc = paper.replace(horizon=0.02)
    jacobi = _run(sc, fmus, order="jacobi")
    gauss_seidel = _run(sc, fmus)
    model = ManipulatorModel(paper.model)
    law = AdaptiveLaw(model)

    def tau(q, dq, t, theta_hat):
        qd, dqd, ddqd = paper.trajectory.evaluate(t)
        out = law.control_law(q, dq, qd, dqd, ddqd, theta_hat, model.theta0,
                              paper.kp, paper.kv, paper.alpha)  # fmt: skip
        return np.array(out[0]).ravel()

    np.testing.assert_allclose(jacobi.tau[0], gauss_seidel.tau[0], rtol=1e-14)
    for k in (1, 7, 20):
        t = jacobi.time[k]
        expected = tau(jacobi.q[k - 1], jacobi.dq[k - 1], t, jacobi.theta_hat[k])
        np.testing.assert_allclose(jacobi.tau[k], expected, rtol=1e-12)
        not_gs = tau(jacobi.q[k], jacobi.dq[k], t, jacobi.theta_hat[k])
        assert np.max(np.abs(jacobi.tau[k] - not_gs)) > 1e-3  # the delay is visible
    assert jacobi.order == "jacobi" and np.max(np.abs(jacobi.q - gauss_seidel.q)) > 0


def test_an_unknown_order_is_bad_input(paper, fmus):
    from vatc.errors import VatcInputError

    with pytest.raises(VatcInputError, match="--order"):
        Master(paper, fmus.controller, fmus.plant, order="seidel")
