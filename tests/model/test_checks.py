"""P1, P2, P5 and linearity (vatc.model.checks) on random states; closed forms of docs/errata.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.errors import VatcInputError
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.model.checks import (
    CheckResult,
    check_linearity,
    check_p1,
    check_p2,
    check_p5,
    run_checks,
    sample_states,
)

ARMS = {
    "paper-hanging": paper_arm("hanging"),
    "paper-upright": paper_arm("upright"),
    "rods3-relative": ArmDescription(
        links=(Link.uniform_rod(2.0, 0.8), Link.uniform_rod(1.5, 0.6), Link(0.7, 0.5, 0.2, 0.03)),
        angles="relative",
        gravity_angle=1.0,
        unknown=("m1", "m3", "I2"),
    ),
    "rods4-absolute": ArmDescription(
        links=tuple(Link(1.0 + i, 0.5 + 0.1 * i, 0.2 + 0.05 * i, 0.02 * (i + 1)) for i in range(4)),
        angles="absolute",
        gravity_angle=math.pi,
        unknown=("m2", "m4", "I1", "I4"),
    ),
}


@pytest.fixture(scope="module", params=list(ARMS), ids=list(ARMS))
def results(request):
    model = ManipulatorModel(ARMS[request.param])
    return model, {r.name: r for r in run_checks(model, samples=300, seed=3)}


def test_p1_skew_symmetry_to_1e_10(results):
    _, res = results
    assert res["P1"].worst < 1e-10
    assert res["P1"].holds


def test_p5_identity_to_1e_10(results):
    _, res = results
    assert res["P5"].worst < 1e-10
    assert res["P5"].holds


def test_p2_and_linearity_hold(results):
    _, res = results
    assert res["P2 symmetric"].worst < 1e-12
    assert res["P2 pos. definite"].worst > 0
    assert res["linearity"].worst < 1e-10
    assert res["linearity"].detail == "d Phi/d theta: 0 structural non-zeros"
    assert all(isinstance(r, CheckResult) and r.samples == 300 for r in res.values())


def test_paper_mass_matrix_closed_form():
    """docs/errata.md: M(q) = [[m1 + m2, m2 c], [m2 c, m2]], c = cos(q2 − q1), l1 = l2 = 1."""
    m1, m2 = 1.0, 10.0
    for direction in ("hanging", "upright"):
        model = ManipulatorModel(paper_arm(direction))
        for q in np.random.default_rng(5).uniform(-np.pi, np.pi, (20, 2)):
            c = math.cos(q[1] - q[0])
            np.testing.assert_allclose(
                model.M(q), [[m1 + m2, m2 * c], [m2 * c, m2]], rtol=0, atol=1e-13
            )


def test_paper_christoffel_and_gravity_closed_forms():
    """docs/errata.md: C(q, y) = m2 sin(q2 − q1) [[0, −y2], [y1, 0]];
    g(q) = ±g ((m1 + m2) sin q1, m2 sin q2), + hanging, − upright."""
    m1, m2, grav = 1.0, 10.0, 9.81
    for direction, sign in (("hanging", 1.0), ("upright", -1.0)):
        model = ManipulatorModel(paper_arm(direction))
        rng = np.random.default_rng(6)
        for _ in range(10):
            q, y = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
            s = math.sin(q[1] - q[0])
            np.testing.assert_allclose(
                model.C(q, y), m2 * s * np.array([[0, -y[1]], [y[0], 0]]), atol=1e-12
            )
            g_closed = sign * grav * np.array([(m1 + m2) * math.sin(q[0]), m2 * math.sin(q[1])])
            np.testing.assert_allclose(model.g(q), g_closed, atol=1e-12)


def test_paper_eigenvalue_range_approaches_closed_form():
    """λm{M} = (21 − √401)/2, λM{M} = (21 + √401)/2, reached at c = ±1 (docs/errata.md)."""
    model = ManipulatorModel(paper_arm())
    (p2_sym, p2_pd) = check_p2(model, sample_states(model, 2000, seed=1))
    lo, hi = (21 - math.sqrt(401)) / 2, (21 + math.sqrt(401)) / 2
    assert lo <= p2_pd.worst < lo + 1e-3
    seen_hi = float(p2_pd.detail.split(",")[1].strip(" ]"))
    assert hi - 1e-3 < seen_hi <= hi + 1e-5
    # At c = ±1 exactly:
    for q in ([0.0, 0.0], [0.0, math.pi]):
        eig = np.linalg.eigvalsh(model.M(q))
        np.testing.assert_allclose(eig, [lo, hi], rtol=1e-12)


def test_checks_detect_a_wrong_coriolis_matrix():
    """A C that is not Christoffel's (C + a skew-free extra term) must fail P1."""
    model = ManipulatorModel(paper_arm())

    class Broken:
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        @property
        def coriolis(self):
            import casadi as ca

            q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
            th, th0 = ca.SX.sym("th", 1), ca.SX.sym("th0", 7)
            C = self.inner.coriolis(q, dq, th, th0) + ca.diag(dq)  # symmetric extra: breaks P1
            return ca.Function("coriolis", [q, dq, th, th0], [C])

    sample = sample_states(model, 50, seed=0)
    assert check_p1(model, sample).holds
    broken = check_p1(Broken(model), sample)
    assert not broken.holds and broken.worst > 1.0


def test_p5_and_linearity_on_one_sample_agree_with_run_checks():
    model = ManipulatorModel(paper_arm())
    sample = sample_states(model, 100, seed=9)
    ran = {r.name: r for r in run_checks(model, samples=100, seed=9)}
    assert check_p5(model, sample).worst == ran["P5"].worst
    assert check_linearity(model, sample).worst == ran["linearity"].worst


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "10"])
def test_bad_sample_count(bad):
    model = ManipulatorModel(paper_arm())
    with pytest.raises(VatcInputError) as err:
        sample_states(model, bad, seed=0)
    assert err.value.field == "samples"


@pytest.mark.parametrize("unknown", [("lc2",), ("m2", "lc2"), ("l1",), ("m1", "lc1")])
def test_nonlinear_theta_is_rejected(unknown):
    """P5 needs τ linear in θ; lc and l enter quadratically (l2 of the last link is absent,
    hence linear, and l1 is not)."""
    d = ArmDescription(paper_arm().links, unknown=unknown)
    with pytest.raises(VatcInputError) as err:
        ManipulatorModel(d)
    assert err.value.field == "unknown"
    assert "unknown" in str(err.value)


def test_nonlinear_message_names_the_culprit():
    """m2 alone is linear; with (m2, lc2) the message must blame lc2 (lc2² in M)."""
    d = ArmDescription(paper_arm().links, unknown=("m2", "lc2"))
    with pytest.raises(VatcInputError, match="not linear in lc2 with"):
        ManipulatorModel(d)


def test_linear_choices_are_accepted():
    for unknown in (("m1",), ("m1", "m2"), ("I1", "I2", "m2"), ("I1",)):
        model = ManipulatorModel(ArmDescription(paper_arm().links, unknown=unknown))
        assert {r.name: r.holds for r in run_checks(model, samples=20)} == dict.fromkeys(
            ["P1", "P2 symmetric", "P2 pos. definite", "P5", "linearity"], True
        )


def test_a_parameter_the_dynamics_ignore_is_rejected():
    # l2 of the last link never enters τ (its mass sits at lc2): Φ would have a zero column.
    with pytest.raises(VatcInputError, match="do not depend on l2"):
        ManipulatorModel(ArmDescription(paper_arm().links, unknown=("l2",)))
