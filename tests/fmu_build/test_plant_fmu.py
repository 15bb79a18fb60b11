"""The plant FMU against CasADi integrations of ManipulatorModel.forward_dynamics."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from fmu_build_driver import OK, Slave

from vatc.fmu_build.codegen import PlantFunctions
from vatc.model import ManipulatorModel


def _cvodes_step(description, params, x, tau, t0, h, amp, omega) -> np.ndarray:
    """x(t0 + h) of q̈ = M⁻¹(τ + d(t) − C q̇ − g) by CVODES, tolerance 1e-13, τ held."""
    model = ManipulatorModel(description)
    n = description.n
    theta = [params[p] for p in description.unknown]
    theta0 = [params[p] for p in description.known_names()]
    tt, xx = ca.SX.sym("t"), ca.SX.sym("x", 2 * n)
    torque = ca.DM(tau) + ca.DM(amp) * ca.sin(omega * (t0 + tt))
    ddq = model.forward_dynamics(xx[:n], xx[n:], torque, theta, theta0)
    integ = ca.integrator(
        "plant", "cvodes", {"x": xx, "t": tt, "ode": ca.vertcat(xx[n:], ddq)}, 0.0, h,
        {"abstol": 1e-13, "reltol": 1e-13},
    )  # fmt: skip
    return np.array(integ(x0=x)["xf"]).ravel()


def _plant_params(description) -> dict:
    return dict(description.parameter_values())


def _rk4_reference(dynamics, t, h, x, tau, params, n) -> np.ndarray:
    """One classical RK4 step in numpy, q̈ from M q̈ = rhs by numpy's LU solve (the FMU uses
    its own Cholesky in C)."""

    def f(tt, xx):
        M, rhs = (np.array(a) for a in dynamics(tt, xx, tau, params, np.zeros(n), 0.0))
        return np.concatenate([xx[n:], np.linalg.solve(M, rhs.ravel())])

    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("which", ["paper_fmus", "two_theta_fmus", "base_parameter_fmus"])
def test_plant_step_equals_rk4_of_the_dynamics(which, request):
    """One fmi2DoStep (one sub-step) = RK4 of PlantFunctions.dynamics in numpy (≤ 1e-13)."""
    built = request.getfixturevalue(which)
    sc = built.scenario
    d = sc.plant_model()
    n = d.n
    dynamics = PlantFunctions(d).dynamics
    rng = np.random.default_rng(3)
    slave = Slave(built.plant_dir)
    slave.init(n_substeps=1, max_step=1.0)
    x = np.array(list(sc.q0) + list(sc.dq0))
    params = np.array(list(_plant_params(d).values()))
    t, h = 0.0, 1e-3
    worst = 0.0
    for _ in range(50):
        tau = rng.uniform(-50, 50, n)
        slave.set_array("tau", tau)
        assert slave.step(t, h) == OK
        expected = _rk4_reference(dynamics, t, h, x, tau, params, n)
        got = np.array(slave.get_array("q", n) + slave.get_array("dq", n))
        worst = max(worst, float(np.max(np.abs(got - expected))))
        x, t = expected, t + h
    assert worst <= 1e-13
    print(f"max |FMU - numpy RK4| = {worst:.1e}")
    slave.free()


@pytest.mark.parametrize("which", ["paper_fmus", "two_theta_fmus", "base_parameter_fmus"])
def test_plant_matches_cvodes_with_disturbance_and_parameters(which, request):
    """Held τ, a disturbance and changed true parameters: RK4 (max_step = step / 4, so 4
    sub-steps) = CVODES to 1e-9."""
    built = request.getfixturevalue(which)
    sc = built.scenario
    d = sc.plant_model()
    n = d.n
    params = _plant_params(d)
    params[d.unknown[-1]] *= 1.3  # a different true value, set as an FMI parameter
    d_true = d.with_parameters(**{d.unknown[-1]: params[d.unknown[-1]]})
    amp, omega = np.array([2.0, -1.5][:n]), 3.0
    slave = Slave(built.plant_dir)
    start = {name: value for name, value in params.items()}
    start.update({f"disturbance_amplitude[{i + 1}]": amp[i] for i in range(n)})
    start["disturbance_omega"] = omega
    slave.init(**start)
    assert slave.get_one("max_step") == sc.step / 4  # 4 RK4 steps per 1 ms step
    rng = np.random.default_rng(11)
    x = np.array(list(sc.q0) + list(sc.dq0))
    assert slave.get_array("q", n) + slave.get_array("dq", n) == pytest.approx(x, abs=0)
    t, h = 0.0, 1e-3
    for _ in range(40):
        tau = rng.uniform(-30, 30, n)
        slave.set_array("tau", tau)
        expected = _cvodes_step(d_true, params, x, tau, t, h, amp, omega)
        assert slave.step(t, h) == OK
        got = np.array(slave.get_array("q", n) + slave.get_array("dq", n))
        assert got == pytest.approx(expected, rel=0, abs=1e-9)
        x, t = got, t + h
    slave.free()


def test_plant_initial_state_from_parameters(paper_fmus):
    """q(0) = q0 and q̇(0) = dq0 as set before initialization."""
    slave = Slave(paper_fmus.plant_dir)
    slave.init(**{"q0[1]": -0.4, "q0[2]": 0.25, "dq0[1]": 1.5, "dq0[2]": -2.0})
    assert slave.get_array("q", 2) == [-0.4, 0.25]
    assert slave.get_array("dq", 2) == [1.5, -2.0]
    slave.free()


def test_plant_of_a_five_link_arm_matches_cvodes(tmp_path):
    """n = 5: the plant solves M q̈ = rhs by its Cholesky in C (no symbolic M⁻¹); 20 steps
    with τ held per step agree with CVODES to 1e-9."""
    from fmu_build_driver import unzip

    from vatc.fmu_build.builder import _build_one
    from vatc.fmu_build.codegen import PLANT_INPUTS, PLANT_OUTPUTS
    from vatc.fmu_build.variables import plant_spec
    from vatc.model.description import ArmDescription, Link
    from vatc.scenarios import load_scenario

    n = 5
    arm = ArmDescription(
        links=tuple(Link.uniform_rod(1.0 + 0.5 * i, 0.5 - 0.05 * i) for i in range(n)),
        angles="relative", unknown=("m5",), name="five",
    )  # fmt: skip
    base = load_scenario("paper")
    sc = base.replace(name="five", model=arm, q0=(0.3,) * n, dq0=(0.0,) * n)  # the plant's
    spec = plant_spec(sc)
    functions = {"PLANT": (PlantFunctions(arm).dynamics, PLANT_INPUTS, PLANT_OUTPUTS)}
    built = _build_one(spec, "plant.c", functions, tmp_path / "work", tmp_path)
    d = unzip(built.archive, tmp_path / "plant")
    source = (d / "sources" / "casadi_functions.c").read_text()
    assert len(source) < 200_000  # M and the bias terms only
    slave = Slave(d)
    slave.init()
    rng = np.random.default_rng(5)
    x = np.array(list(sc.q0) + list(sc.dq0))
    params = _plant_params(arm)
    t, h = 0.0, 1e-3
    for _ in range(20):
        tau = rng.uniform(-5, 5, n)
        slave.set_array("tau", tau)
        expected = _cvodes_step(arm, params, x, tau, t, h, np.zeros(n), 0.0)
        assert slave.step(t, h) == OK
        got = np.array(slave.get_array("q", n) + slave.get_array("dq", n))
        assert got == pytest.approx(expected, rel=0, abs=1e-9)
        x, t = got, t + h
    slave.free()
