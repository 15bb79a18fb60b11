"""tracking_metrics on signals with closed-form integrals and crossing times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.simulation.metrics import METRIC_KEYS, tracking_metrics

T = np.linspace(0.0, 10.0, 10001)


def test_exponential_error_closed_forms():
    # q̃ = (0.6 e^(−t), 0.8 e^(−t)): ‖q̃‖ = e^(−t); θ̂ = 10 + 5 e^(−t) against θ = 10
    e = np.column_stack([0.6 * np.exp(-T), 0.8 * np.exp(-T)])
    theta_hat = (10 + 5 * np.exp(-T))[:, None]
    m = tracking_metrics(T, e, theta_hat, np.array([10.0]))
    assert tuple(m) == METRIC_KEYS
    assert m["iae"] == pytest.approx(1 - math.exp(-10), rel=1e-6)
    assert m["ise"] == pytest.approx((1 - math.exp(-20)) / 2, rel=1e-6)
    assert m["max_error"] == pytest.approx(1.0)
    assert m["final_error"] == pytest.approx(math.exp(-10))
    # last grid time with e^(−t) ≥ 0.01: t ≤ ln 100 = 4.60517
    assert m["settling_time"] == pytest.approx(4.605)
    # last grid time with 0.5 e^(−t) ≥ 0.01: t ≤ ln 50 = 3.91202
    assert m["theta_settling_time"] == pytest.approx(3.912)
    assert m["max_theta_error"] == pytest.approx(5.0)


def test_never_and_always_settled():
    e = np.full((len(T), 2), 0.1)
    m = tracking_metrics(T, e, np.full((len(T), 1), 10.0), [10.0])
    assert m["settling_time"] is None  # still outside the band at the end
    assert m["theta_settling_time"] == 0.0  # always inside
    assert m["iae"] == pytest.approx(10 * 0.1 * math.sqrt(2))


def test_several_parameters_use_the_worst_relative_error():
    theta = np.array([10.0, 2.0])
    theta_hat = np.column_stack([np.full(len(T), 10.0), 2.0 + 0.1 * (T < 3.0)])  # 5% until t = 3
    m = tracking_metrics(T, np.zeros((len(T), 2)), theta_hat, theta)
    assert m["theta_settling_time"] == pytest.approx(T[T < 3.0][-1])
    assert m["max_theta_error"] == pytest.approx(0.1)


def test_tail_metrics_cover_the_last_fifth():
    from vatc.simulation.metrics import tail_metrics

    e = np.column_stack([np.where(T >= 8.0, 0.3, 1.0), np.where(T >= 8.0, 0.4, 0.0)])
    theta_hat = (10.0 + np.where(T >= 8.0, 0.2, 5.0))[:, None]
    m = tail_metrics(T, e, theta_hat, [10.0])
    assert m["tail_rms_error"] == pytest.approx(0.5)
    assert m["tail_max_theta_error"] == pytest.approx(0.2)
