"""``vatc model show``: the printed M, C, g, Φ, Λ against the paper arm's closed forms, and
the printer (vatc.model.pretty) against CasADi itself on arms the closed forms do not cover.
"""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.model import ArmDescription, Link, model_of
from vatc.model.pretty import matrix, model_expressions

G = 9.81


def _evaluate(expr: str, values: dict[str, float]) -> float:
    """A plain expression of `model show --json` (only +, -, *, **, sin, cos, names)."""
    return float(eval(expr, {"__builtins__": {}, "sin": math.sin, "cos": math.cos}, values))


def _closed_forms(q, dq, v, w, m1, m2):
    """The paper arm (l1 = l2 = 1, point masses, absolute angles, hanging): M, C, g, Φ, Λ
    with c = cos(q2 − q1), s = sin(q2 − q1) (Φ row 2 with the derived +s w1², erratum 1)."""
    c, s = math.cos(q[1] - q[0]), math.sin(q[1] - q[0])
    return {
        "M(q)": [[m1 + m2, m2 * c], [m2 * c, m2]],
        "C(q, dq)": [[0.0, -m2 * s * dq[1]], [m2 * s * dq[0], 0.0]],
        "g(q)": [[(m1 + m2) * G * math.sin(q[0])], [m2 * G * math.sin(q[1])]],
        "Phi(v, w, q)": [
            [v[0] + c * v[1] - s * w[1] ** 2 + G * math.sin(q[0])],
            [c * v[0] + v[1] + s * w[0] ** 2 + G * math.sin(q[1])],
        ],
        "Lambda(v, w, q)": [[m1 * (v[0] + G * math.sin(q[0]))], [0.0]],
    }


def test_model_show_json_matches_the_paper_closed_forms():
    result = CliRunner().invoke(main, ["model", "show", "paper", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["theta"] == {"m2": 10.0} and data["dropped"] == ["I1", "I2"]
    params = {**data["theta0"], **data["theta"]}
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, dq, v, w = rng.uniform(-3, 3, size=(4, 2))
        values = {**params}
        for name, x in (("q", q), ("dq", dq), ("v", v), ("w", w)):
            values.update({f"{name}{i + 1}": float(x[i]) for i in range(2)})
        expected = _closed_forms(q, dq, v, w, params["m1"], params["m2"])
        for key, rows in expected.items():
            got = [[_evaluate(e, values) for e in row] for row in data["expressions"][key]]
            np.testing.assert_allclose(got, rows, rtol=1e-12, atol=1e-12, err_msg=key)


def test_model_show_text_and_latex():
    text = CliRunner().invoke(main, ["model", "show"]).stdout
    assert "l1 lc2 m2 cos(q1 − q2)" in text  # M12, collected and ordered
    assert "− l1 lc2 w1² sin(q1 − q2)" in text  # Φ row 2: + l1 l2 sin(q2 − q1) w1²
    latex = CliRunner().invoke(main, ["model", "show", "--latex"]).stdout
    assert latex.count(r"\begin{bmatrix}") == 5 and r"\dot{q}_{2}" in latex
    upright = CliRunner().invoke(main, ["model", "show", "paper-literal"]).stdout
    assert "−9.81 lc2 m2 sin(q2)" in upright  # cos(q − π) reduced: gravity sign flips


def _relative_arm() -> ArmDescription:
    links = (
        Link(m=1.3, l=0.7, lc=0.3, I=0.05),
        Link(m=0.9, l=0.5, lc=0.2, I=0.02),
        Link(m=0.4, l=0.3, lc=0.15, I=0.0),
    )
    return ArmDescription(
        name="three", links=links, angles="relative", unknown=("m3", "I2"), gravity_angle=1.0
    )


def test_printer_reproduces_casadi_on_a_three_link_relative_arm():
    # every entry printed as plain text, evaluated, against CasADi's own numeric Function
    model = model_of(_relative_arm())
    d = model.description
    exprs = model_expressions(model, drop_zero=False)
    plain = {key: matrix(e, "plain") for key, e in exprs.items()}
    params = {
        **dict(zip(d.unknown, model.theta, strict=True)),
        **dict(zip(d.known_names(), model.theta0, strict=True)),
    }
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, dq, v, w = rng.uniform(-2, 2, size=(4, 3))
        values = dict(params)
        for name, x in (("q", q), ("dq", dq), ("v", v), ("w", w)):
            values.update({f"{name}{i + 1}": float(x[i]) for i in range(3)})
        th, th0 = model.theta, model.theta0
        numeric = {
            "M": model.mass_matrix(q, th, th0),
            "C": model.coriolis(q, dq, th, th0),
            "g": model.gravity(q, th, th0),
            "Phi": model.regressor(v, w, q, th0),
            "Lambda": model.known_part(v, w, q, th0),
        }
        for key, rows in plain.items():
            got = [[_evaluate(e, values) for e in row] for row in rows]
            np.testing.assert_allclose(
                got, np.array(numeric[key]), rtol=1e-11, atol=1e-11, err_msg=key
            )


def test_printer_refuses_what_it_cannot_write():
    from vatc.model.pretty import UnsupportedExpression, to_poly

    x = ca.SX.sym("x")
    with pytest.raises(UnsupportedExpression):
        to_poly(ca.sqrt(x))
    with pytest.raises(UnsupportedExpression):
        to_poly(1 / x)
    assert to_poly(2 * ca.sin(x + math.pi)) == {(("sin(x)", 1),): -2.0}
