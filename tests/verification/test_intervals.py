"""The interval interpreter: point evaluation, containment on random boxes, symmetries."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.verification import intervals as iv


def _many_ops() -> ca.Function:
    x = ca.SX.sym("x", 3)
    exprs = [
        ca.sin(x[0]) * ca.cos(x[1]) + x[2] ** 3,
        ca.exp(x[0] / 3) - ca.log(2 + x[1] ** 2),
        ca.sqrt(1 + x[2] ** 2) / (3 + ca.sin(x[1])),
        ca.fabs(x[0] - x[1]) + ca.fmin(x[0], x[2]) * ca.fmax(x[1], x[2]),
        ca.if_else(x[0] < x[1], x[2] ** 2, -x[2]),
        (2.5 + x[0] ** 2) ** 1.5 + (x[1] - x[0]) ** 4 - 1 / (4 + x[2] ** 2),
        ca.atan(x[0]) * ca.tanh(x[1]) + 2 * x[2],
    ]
    return ca.Function("many", [x], [ca.vertcat(*exprs)])


def _model_functions():
    paper = ManipulatorModel(paper_arm())
    three = ManipulatorModel(
        ArmDescription(
            links=(
                Link.uniform_rod(2.0, 0.8),
                Link.uniform_rod(1.5, 0.6),
                Link(0.7, 0.4, 0.3, 0.01),
            ),
            angles="relative",
            unknown=("m3",),
        )
    )
    out = []
    for m in (paper, three):
        n = m.n
        q, dq, v = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("v", n)
        exprs = ca.vertcat(
            ca.vec(m.mass_matrix(q, m.theta, m.theta0)),
            ca.vec(m.coriolis(q, dq, m.theta, m.theta0)),
            m.gravity(q, m.theta, m.theta0),
            ca.vec(m.regressor(v, dq, q, m.theta0)),
        )
        out.append(ca.Function("model", [ca.vertcat(q, dq, v)], [exprs]))
    return out


FUNCTIONS = [_many_ops(), *_model_functions()]


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.name())
def test_degenerate_intervals_give_the_float_value(f):
    rng = np.random.default_rng(0)
    n = f.nnz_in(0)
    fi = iv.IntervalFunction(f)
    x = rng.uniform(-2, 2, (n, 50))
    ((lo, hi),) = fi(iv.point(x))
    exact = np.array(f.map(50)(x))
    assert np.all(lo <= exact) and np.all(exact <= hi)
    # the enclosure of a point is a few ulp wide
    assert np.all(hi - lo <= 1e-12 * (1 + np.abs(exact)))


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.name())
def test_enclosure_contains_every_sampled_value(f):
    rng = np.random.default_rng(1)
    n = f.nnz_in(0)
    fi = iv.IntervalFunction(f)
    centre = rng.uniform(-3, 3, (n, 40))
    radius = rng.uniform(0, 1.5, (n, 40)) ** 2
    ((lo, hi),) = fi((centre - radius, centre + radius))
    fm = f.map(40)
    for _ in range(30):
        x = centre + radius * rng.uniform(-1, 1, (n, 40))
        x[:, :5] = (centre + radius * np.sign(rng.uniform(-1, 1, (n, 40))))[:, :5]  # corners
        val = np.array(fm(x))
        assert np.all(lo <= val) and np.all(val <= hi)


def test_trig_extrema_and_squares():
    lo, hi = iv.cos((np.array([-0.1, 3.0, 0.5]), np.array([0.1, 3.3, 7.0])))
    assert lo[0] == pytest.approx(np.cos(0.1), abs=1e-14) and hi[0] == 1.0
    assert lo[1] == -1.0
    assert (lo[2], hi[2]) == (-1.0, 1.0)
    slo, shi = iv.sq((np.array([-2.0]), np.array([1.0])))
    assert slo[0] == 0.0 and shi[0] == pytest.approx(4.0)


def test_symmetries_of_the_model_are_found():
    for angles, expected in (("absolute", [0]), ("relative", [0])):
        d = paper_arm().__class__(
            links=paper_arm().links, angles=angles, gravity=9.81, unknown=("m2",)
        )
        m = ManipulatorModel(d)
        q = ca.SX.sym("q", 2)
        fm = ca.Function("M", [q], [m.mass_matrix(q, m.theta, m.theta0)])
        fg = ca.Function("g", [q], [m.gravity(q, m.theta, m.theta0)])
        assert iv.invariant_coordinates(fm, 0, range(2)) == expected
        assert iv.invariant_coordinates(fg, 0, range(2)) == []  # gravity sees absolute angles
    # and the symmetry is real: M is unchanged by a common shift of absolute angles
    m = ManipulatorModel(paper_arm())
    q = np.array([0.3, -1.2])
    assert np.allclose(m.M(q), m.M(q + 0.77))


def test_selector_of_fmin_fmax_derivatives_is_bounded():
    x = ca.SX.sym("x")
    f = ca.Function("d", [x], [ca.jacobian(ca.fmin(ca.fmax(x, 0), 1) ** 3, x)])
    fi = iv.IntervalFunction(f)
    ((lo, hi),) = fi((np.array([[-0.5, 0.5, 0.9]]), np.array([[0.5, 1.5, 1.1]])))
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    assert np.all(hi <= 3.0 + 1e-12) and np.all(lo >= -1e-12)
    for xv in np.linspace(-0.5, 1.5, 41):
        val = float(f(xv))
        inside = [(a <= xv <= b) for a, b in ((-0.5, 0.5), (0.5, 1.5), (0.9, 1.1))]
        for j, ok in enumerate(inside):
            if ok:
                assert lo[0, j] <= val <= hi[0, j]
