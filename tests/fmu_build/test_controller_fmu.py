"""The controller FMU against the Python model: τ of (11), θ̂ of (12)/(28), λ(t), q̃, s."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from fmu_build_driver import OK, Slave

from vatc.control import AdaptiveLaw, LambdaSchedule, Trajectory
from vatc.model import ManipulatorModel

RNG_SEED = 20240605


def _law(scenario) -> AdaptiveLaw:
    return AdaptiveLaw(ManipulatorModel(scenario.model))


def _random_parameters(rng, scenario) -> dict:
    model = scenario.model
    values = {"kp": rng.uniform(10, 300), "kv": rng.uniform(10, 300), "alpha": rng.uniform(1, 10)}
    for name, value in zip(model.known_names(), model.theta0(), strict=True):
        values[name] = value * rng.uniform(0.5, 1.5) + (0.1 if value == 0 else 0.0)
    for j in range(1, model.n_theta + 1):
        values[f"theta_hat0[{j}]"] = rng.uniform(0.5, 12)
        values[f"gamma[{j}]"] = rng.uniform(0.5, 5)
    return values


def _inputs(rng, n) -> dict:
    return {
        "q": rng.uniform(-3, 3, n),
        "dq": rng.uniform(-5, 5, n),
        "q_ref": rng.uniform(-3, 3, n),
        "dq_ref": rng.uniform(-5, 5, n),
        "ddq_ref": rng.uniform(-40, 40, n),
    }


def _set_inputs(slave: Slave, u: dict) -> None:
    for block, values in u.items():
        slave.set_array(block, values)


def _theta0(scenario, params: dict) -> np.ndarray:
    return np.array([params[k] for k in scenario.model.known_names()])


@pytest.mark.parametrize("which", ["paper_fmus", "two_theta_fmus", "base_parameter_fmus"])
def test_tau_equals_control_law(which, request):
    """τ, q̃, s from the FMU = AdaptiveLaw.control_law for random inputs, 1e-12 relative."""
    built = request.getfixturevalue(which)
    sc = built.scenario
    n, l = sc.model.n, sc.model.n_theta
    law = _law(sc)
    rng = np.random.default_rng(RNG_SEED)
    worst = 0.0
    for _ in range(4):  # instances with random parameters
        params = _random_parameters(rng, sc)
        slave = Slave(built.controller_dir)
        slave.init(builtin_reference=False, **params)
        theta_hat = np.array([params[f"theta_hat0[{j}]"] for j in range(1, l + 1)])
        for _ in range(25):  # random inputs at the same instant
            u = _inputs(rng, n)
            _set_inputs(slave, u)
            tau, e, _, s = law.control_law(
                u["q"], u["dq"], u["q_ref"], u["dq_ref"], u["ddq_ref"], theta_hat,
                _theta0(sc, params), params["kp"], params["kv"], params["alpha"],
            )  # fmt: skip
            for block, ref in (("tau", tau), ("e", e), ("s", s)):
                got = np.array(slave.get_array(block, n))
                ref = np.array(ref).ravel()
                err = np.max(np.abs(got - ref)) / max(1.0, np.max(np.abs(ref)))
                worst = max(worst, err)
                assert err < 1e-12, (block, got, ref)
            assert slave.get_array("theta_hat", l) == pytest.approx(theta_hat, rel=0, abs=0)
        slave.free()
    print(f"worst relative difference of tau/e/s: {worst:.2e}")


def _cvodes_theta(sc, params, u, theta_hat, t0, h, *, extrapolate, builtin) -> np.ndarray:
    """θ̂(t0 + h) of (28) by CVODES (tolerance 1e-13) with the FMU's documented input model."""
    law = _law(sc)
    n, l = sc.model.n, sc.model.n_theta
    tau, th = ca.SX.sym("tau"), ca.SX.sym("theta_hat", l)
    k = 1.0 if extrapolate else 0.0
    if builtin:
        traj = Trajectory.sine_cosine(
            [params[f"reference_amplitude[{i}]"] for i in range(1, n + 1)],
            params["reference_omega"],
            n,
        )
        q_ref, dq_ref, ddq_ref = traj.function(t0 + tau)
    else:
        q_ref = u["q_ref"] + k * (tau * u["dq_ref"] + tau**2 / 2 * u["ddq_ref"])
        dq_ref = u["dq_ref"] + k * tau * u["ddq_ref"]
        ddq_ref = ca.DM(u["ddq_ref"])
    sched = LambdaSchedule(
        kind="exponential", a=params["lambda_a"], b=params["lambda_b"], p=params["lambda_p"]
    )
    a, b, p = sched.coefficients()
    anchor = np.array([params[f"theta_hat0[{j}]"] for j in range(1, l + 1)])
    dtheta, _ = law.update_law(
        t0 + tau, u["q"] + k * tau * u["dq"], u["dq"], q_ref, dq_ref, ddq_ref, th, anchor,
        _theta0(sc, params), params["alpha"],
        np.array([params[f"gamma[{j}]"] for j in range(1, l + 1)]), a, b, p,
    )  # fmt: skip
    integ = ca.integrator(
        "theta", "cvodes", {"x": th, "t": tau, "ode": dtheta}, 0.0, h,
        {"abstol": 1e-13, "reltol": 1e-13},
    )  # fmt: skip
    return np.array(integ(x0=theta_hat)["xf"]).ravel()


def _theta_run(built, *, extrapolate, builtin, n_substeps, steps=20) -> float:
    """Largest |θ̂_FMU − θ̂_CVODES| over ``steps`` random steps of 2 ms (each from the FMU's θ̂)."""
    sc = built.scenario
    n, l = sc.model.n, sc.model.n_theta
    rng = np.random.default_rng(7)
    params = _random_parameters(rng, sc)
    params.update(lambda_a=20.0, lambda_b=1.0, lambda_p=0.5)  # all three factors of λ(t)
    params.update({"reference_amplitude[1]": 0.7, "reference_amplitude[2]": 1.2})
    params["reference_omega"] = 2 * np.pi
    slave = Slave(built.controller_dir)
    slave.init(
        builtin_reference=builtin, extrapolate_inputs=extrapolate, lambda_kind=2,
        n_substeps=n_substeps, max_step=1.0, **params,
    )  # fmt: skip
    theta_hat = np.array([params[f"theta_hat0[{j}]"] for j in range(1, l + 1)])
    t, h = 0.0, 2e-3
    worst = 0.0
    for _ in range(steps):
        u = {k: v * 0.2 for k, v in _inputs(rng, n).items()}
        _set_inputs(slave, u)
        expected = _cvodes_theta(
            sc, params, u, theta_hat, t, h, extrapolate=extrapolate, builtin=builtin
        )
        assert slave.step(t, h) == OK
        t += h
        got = np.array(slave.get_array("theta_hat", l))
        worst = max(worst, float(np.max(np.abs(got - expected))))
        theta_hat = got
    slave.free()
    return worst


@pytest.mark.parametrize("extrapolate", [True, False], ids=["extrapolated", "held"])
@pytest.mark.parametrize("builtin", [False, True], ids=["inputs", "builtin"])
def test_theta_step_matches_cvodes(paper_fmus, extrapolate, builtin):
    """fmi2DoStep advances θ̂ by (28) with the documented input model: 4 RK4 sub-steps of
    0.5 ms agree with CVODES (tolerance 1e-13) to 1e-9 (θ̂ ≈ 1..12 kg, θ̂̇ up to ~1e3 kg/s)."""
    worst = _theta_run(paper_fmus, extrapolate=extrapolate, builtin=builtin, n_substeps=4)
    assert worst < 1e-9


def test_theta_step_is_fourth_order(paper_fmus):
    """Halving the sub-step divides the error by ~16: the step is the classical RK4."""
    e1 = _theta_run(paper_fmus, extrapolate=True, builtin=True, n_substeps=1, steps=5)
    e2 = _theta_run(paper_fmus, extrapolate=True, builtin=True, n_substeps=2, steps=5)
    assert 10 < e1 / e2 < 22, (e1, e2)


def test_builtin_reference_and_lambda(paper_fmus):
    """Built-in reference: q̃ = q − q_d(t) of Trajectory; λ(t) = LambdaSchedule(t)."""
    sc = paper_fmus.scenario
    n = sc.model.n
    slave = Slave(paper_fmus.controller_dir)
    slave.init(builtin_reference=True)
    q = np.array([0.3, -0.2])
    t, h = 0.0, sc.step
    for k in range(50):
        slave.set_array("q", q)
        qd, _, _ = sc.trajectory.evaluate(t)
        assert slave.get_array("e", n) == pytest.approx(q - qd, abs=1e-14)
        assert slave.get_one("lambda") == pytest.approx(sc.lambda_schedule(t), rel=1e-14)
        assert slave.step(t, h) == OK
        t = (k + 1) * h
    slave.free()


def test_lambda_kind_none_and_sigma_anchor(paper_fmus):
    """kind none gives λ ≡ 0 whatever lambda_a; without the anchor θ̂ leaks to 0 (σ-mod.)."""
    sc = paper_fmus.scenario
    slave = Slave(paper_fmus.controller_dir)
    slave.init(lambda_kind=1, lambda_a=5.0)
    assert slave.get_one("lambda") == 0.0
    slave.free()
    # q = q_d, q̇ = q̇_d (s = 0): only the leak acts: θ̂̇ = −σ θ̂ with σ = 3
    slave = Slave(paper_fmus.controller_dir)
    slave.init(
        lambda_kind=4, lambda_a=3.0, lambda_b=0.0, lambda_p=0.0, lambda_anchor_initial=False,
        builtin_reference=False, extrapolate_inputs=False,
    )  # fmt: skip
    h = 1e-3
    for k in range(100):
        assert slave.step(k * h, h) == OK
    theta = slave.get_one("theta_hat[1]")
    assert theta == pytest.approx(sc.theta_hat0[0] * np.exp(-3.0 * 0.1), rel=1e-12)
    slave.free()
