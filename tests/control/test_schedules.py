"""λ(t) schedules of the update law (12): values, L1 (Remark 2), mapping, bad input."""

from __future__ import annotations

import math

import casadi as ca
import pytest

from vatc.control import LambdaSchedule, lambda_expression
from vatc.errors import VatcInputError

TIMES = (0.0, 0.3, 1.0, 4.0, 25.0)


@pytest.mark.parametrize(
    "schedule, closed_form, integrable, anchor_initial",
    [
        (LambdaSchedule.none(), lambda t: 0.0, True, True),
        (LambdaSchedule.exponential(20.0, 1.0), lambda t: 20.0 * math.exp(-t), True, True),
        (LambdaSchedule.power(3.0, 1.5), lambda t: 3.0 / (t + 1) ** 1.5, True, True),
        (LambdaSchedule.power(3.0, 1.0), lambda t: 3.0 / (t + 1), False, True),
        (LambdaSchedule.sigma(0.2), lambda t: 0.2, False, False),
    ],
)
def test_values(schedule, closed_form, integrable, anchor_initial):
    a, b, p = schedule.coefficients()
    for t in TIMES:
        assert schedule(t) == pytest.approx(closed_form(t), rel=1e-15, abs=0)
        assert float(lambda_expression(t, a, b, p)) == pytest.approx(closed_form(t), rel=1e-15)
    assert schedule.is_integrable() is integrable
    assert schedule.anchor_initial is anchor_initial


def test_paper_schedule_integral():
    """λ(t) = 20 e^(−t) ∈ L1 with ∫0^∞ λ = 20 (Remark 2)."""
    t = ca.SX.sym("t")
    lam = ca.Function("lam", [t], [lambda_expression(t, 20.0, 1.0, 0.0)])
    # The exact antiderivative −20 e^(−t) against a fine trapezoid on [0, 40].
    n = 40001
    h = 40.0 / (n - 1)
    vals = [float(lam(k * h)) for k in range(n)]
    trapezoid = h * (sum(vals) - 0.5 * (vals[0] + vals[-1]))
    assert trapezoid == pytest.approx(20.0 * (1 - math.exp(-40.0)), rel=1e-6)


def test_mapping_round_trip():
    for s in (
        LambdaSchedule.none(),
        LambdaSchedule.exponential(20.0, 1.0),
        LambdaSchedule.power(1.0, 2.0),
        LambdaSchedule.sigma(0.1),
    ):
        assert LambdaSchedule.from_mapping(s.to_mapping()) == s


@pytest.mark.parametrize(
    "data, field",
    [
        ({"kind": "cubic"}, "lambda_schedule.kind"),
        ({"kind": "exponential", "a": 1.0}, "lambda_schedule.b"),
        ({"kind": "exponential", "a": -1.0, "b": 1.0}, "lambda_schedule.a"),
        ({"kind": "exponential", "a": math.nan, "b": 1.0}, "lambda_schedule.a"),
        ({"kind": "power", "a": 1.0, "p": 2.0, "b": 1.0}, "lambda_schedule.b"),
    ],
)
def test_bad_schedule(data, field):
    with pytest.raises(VatcInputError) as err:
        LambdaSchedule.from_mapping(data)
    assert err.value.field == field


def test_schedule_for_maps_each_law():
    """The one law -> λ mapping of simulate, compare, cosim and sweep."""
    from vatc.control.schedules import LAWS, schedule_for

    variant = LambdaSchedule.power(3.0, 1.5)
    assert LAWS == ("variant", "traditional", "sigma")
    assert schedule_for("variant", variant) is variant
    traditional = schedule_for("traditional", variant, sigma=0.4)  # σ is for the sigma law only
    assert traditional == LambdaSchedule.none() and traditional(0.0) == 0.0
    sigma = schedule_for("sigma", variant, 0.4)
    assert sigma.kind == "sigma" and sigma(7.0) == 0.4 and not sigma.anchor_initial
    assert list(sigma.anchor([2.0, 3.0])) == [0.0, 0.0]  # θ̂ leaks to 0, not to θ̂(0)


@pytest.mark.parametrize(
    ("law", "sigma", "field"),
    [("sigma", None, "sigma"), ("sigma", -1.0, "lambda_schedule.a"), ("cubic", None, "law")],
)
def test_schedule_for_bad_input(law, sigma, field):
    from vatc.control.schedules import schedule_for

    with pytest.raises(VatcInputError) as info:
        schedule_for(law, LambdaSchedule.exponential(20.0, 1.0), sigma)
    assert info.value.field == field
