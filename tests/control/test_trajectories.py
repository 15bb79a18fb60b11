"""Reference trajectories: exact derivatives against closed forms (assumption A.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.control import Trajectory
from vatc.errors import VatcInputError

TIMES = np.linspace(0.0, 3.0, 17)


def test_sine_cosine_closed_form():
    """q_d = (A sin ωt, A cos ωt): q̇_d = Aω (cos, −sin), q̈_d = −Aω² (sin, cos) (docs/errata.md)."""
    a, w = 0.7, 2 * math.pi
    traj = Trajectory.sine_cosine(a, w)
    for t in TIMES:
        q, dq, ddq = traj.evaluate(t)
        s, c = math.sin(w * t), math.cos(w * t)
        np.testing.assert_allclose(q, [a * s, a * c], atol=1e-14)
        np.testing.assert_allclose(dq, [a * w * c, -a * w * s], atol=1e-13)
        np.testing.assert_allclose(ddq, [-a * w * w * s, -a * w * w * c], atol=1e-12)
        # ‖q̇_d‖ = Aω and ‖q̈_d‖ = Aω² at every t.
        assert np.linalg.norm(dq) == pytest.approx(a * w, rel=1e-14)
        assert np.linalg.norm(ddq) == pytest.approx(a * w * w, rel=1e-14)
    assert traj.speed_bounds(10.0) == pytest.approx((a * w, a * w * w))


def test_sine_cosine_per_joint_amplitudes_and_more_joints():
    traj = Trajectory.sine_cosine([0.5, 1.0, 0.2], 1.0, n=3)
    q, dq, _ = traj.evaluate(0.4)
    np.testing.assert_allclose(q, [0.5 * math.sin(0.4), math.cos(0.4), 0.2 * math.sin(0.4)])
    np.testing.assert_allclose(dq, [0.5 * math.cos(0.4), -math.sin(0.4), 0.2 * math.cos(0.4)])
    # ‖q̇_d‖² = sin² t + 0.29 cos² t: the sampled peak is 1, at t = π/2 (on the grid).
    bound, _ = traj.speed_bounds(2 * math.pi, samples=4001)
    assert bound == pytest.approx(1.0, rel=1e-12)


def test_setpoint():
    traj = Trajectory.setpoint([0.3, -0.2])
    for t in (0.0, 1.5, 100.0):
        q, dq, ddq = traj.evaluate(t)
        np.testing.assert_allclose(q, [0.3, -0.2])
        np.testing.assert_array_equal(dq, [0.0, 0.0])
        np.testing.assert_array_equal(ddq, [0.0, 0.0])
    assert traj.speed_bounds(5.0) == (0.0, 0.0)


def test_quintic_endpoints_rest_and_closed_form():
    q0, q1, T, t0 = np.array([0.0, 1.0]), np.array([1.0, -0.5]), 2.0, 0.5
    traj = Trajectory.quintic(q0.tolist(), q1.tolist(), T, start_time=t0)
    for t, q_expect in ((0.0, q0), (t0, q0), (t0 + T, q1), (10.0, q1)):
        q, dq, ddq = traj.evaluate(t)
        np.testing.assert_allclose(q, q_expect, atol=1e-14)
        np.testing.assert_allclose(dq, 0.0, atol=1e-12)  # at rest before, at and after
        np.testing.assert_allclose(ddq, 0.0, atol=1e-12)
    delta = q1 - q0
    for tau in (0.1, 0.5, 0.8):
        q, dq, ddq = traj.evaluate(t0 + tau * T)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
        np.testing.assert_allclose(q, q0 + delta * s, atol=1e-14)
        np.testing.assert_allclose(dq, delta * ds, atol=1e-13)
        np.testing.assert_allclose(ddq, delta * dds, atol=1e-12)
    # Peaks: speed 15/8 Δ/T at the middle, acceleration 10√3/3 Δ/T² at τ = (3 − √3)/6.
    speed, accel = traj.speed_bounds(t0 + T + 1.0, samples=200001)
    norm = float(np.linalg.norm(delta))
    assert speed == pytest.approx(15 / 8 * norm / T, rel=1e-6)
    assert accel == pytest.approx(10 * math.sqrt(3) / 3 * norm / T**2, rel=1e-4)


def test_mapping_round_trip():
    for traj in (
        Trajectory.sine_cosine(1.0, 6.0),
        Trajectory.setpoint([0.1, 0.2]),
        Trajectory.quintic([0, 0], [1, 1], 3.0, 1.0),
    ):
        assert Trajectory.from_mapping(traj.to_mapping(), traj.n) == traj


@pytest.mark.parametrize(
    "data, field",
    [
        ({"kind": "spiral"}, "trajectory.kind"),
        ({"kind": "sine_cosine", "amplitude": 1.0}, "trajectory.omega"),
        ({"kind": "sine_cosine", "amplitude": 1.0, "omega": -1.0}, "trajectory.omega"),
        (
            {"kind": "sine_cosine", "amplitude": [1.0, 2.0, 3.0], "omega": 1.0},
            "trajectory.amplitude",
        ),
        ({"kind": "sine_cosine", "amplitude": math.nan, "omega": 1.0}, "trajectory.amplitude"),
        ({"kind": "setpoint", "q": [0.0]}, "trajectory.q"),
        ({"kind": "setpoint", "q": [0.0, 0.0], "omega": 1}, "trajectory.omega"),
        (
            {"kind": "quintic", "q_start": [0, 0], "q_end": [1, 1], "duration": 0.0},
            "trajectory.duration",
        ),
        (
            {"kind": "quintic", "q_start": [0], "q_end": [1, 1], "duration": 1.0},
            "trajectory.q_start",
        ),
        (
            {"kind": "quintic", "q_start": [0, 0], "q_end": [1], "duration": 1.0},
            "trajectory.q_end",
        ),
    ],
)
def test_bad_trajectory(data, field):
    with pytest.raises(VatcInputError) as err:
        Trajectory.from_mapping(data, 2)
    assert err.value.field == field


def test_constructor_errors_name_the_scenario_key():
    """The kind constructors and from_mapping report the same field (trajectory.<key>)."""
    with pytest.raises(VatcInputError) as err:
        Trajectory.sine_cosine(1.0, -1.0)
    assert err.value.field == "trajectory.omega"


def test_sine_per_joint_closed_form():
    """q_d,i = o_i + A_i sin(ω_i t + φ_i): derivatives A ω cos, −A ω² sin, per joint."""
    a, w, o, ph = [0.4, 0.3, 0.2], [1.0, 2.0, 3.5], [0.0, -1.5, 2.0], [0.0, 0.7, -1.2]
    traj = Trajectory.from_mapping(
        {"kind": "sine", "amplitude": a, "omega": w, "offset": o, "phase": ph}, 3
    )
    a, w, o, ph = map(np.array, (a, w, o, ph))
    for t in TIMES:
        q, dq, ddq = traj.evaluate(t)
        np.testing.assert_allclose(q, o + a * np.sin(w * t + ph), atol=1e-14)
        np.testing.assert_allclose(dq, a * w * np.cos(w * t + ph), atol=1e-13)
        np.testing.assert_allclose(ddq, -a * w * w * np.sin(w * t + ph), atol=1e-12)
    # equal ω and phases a quarter turn apart on two joints: ‖q̇_d‖ = A ω at every t
    circle = Trajectory.sine(0.5, 2.0, 2, phase=[0.0, math.pi / 2])
    assert circle.speed_bounds(5.0) == pytest.approx((1.0, 2.0), rel=1e-9)


def test_sine_scalars_broadcast_and_defaults():
    traj = Trajectory.from_mapping({"kind": "sine", "amplitude": 0.1, "omega": 2.0}, 7)
    assert traj.get("offset") == (0.0,) * 7 and traj.get("omega") == (2.0,) * 7
    assert Trajectory.from_mapping(traj.to_mapping(), 7) == traj
    with pytest.raises(
        VatcInputError, match="trajectory.phase: expected a number or an array of 7"
    ):
        Trajectory.from_mapping({"kind": "sine", "amplitude": 0.1, "omega": 1, "phase": [0, 1]}, 7)
    with pytest.raises(VatcInputError, match="trajectory.omega"):
        Trajectory.from_mapping({"kind": "sine", "amplitude": 0.1, "omega": -1.0}, 2)
