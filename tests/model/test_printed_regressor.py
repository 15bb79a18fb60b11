"""The printed Φ_d and Λ of section 3 against the derivation (docs/errata.md, erratum 1).

The comparison is computed by vatc.model.printed_regressor; these tests assert its findings,
and check the comparator itself: against a textbook closed form it must find no difference.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vatc.model import paper_arm
from vatc.model import printed_regressor as paper_mod
from vatc.model.printed_regressor import (
    basis_names,
    basis_values,
    compare_printed,
    decompose,
    format_combination,
    is_paper_form,
    length_variant,
    recompose,
    term_names,
)


def differing(comparison) -> set[tuple[str, int, str]]:
    return {(t.quantity, t.row, t.term) for t in comparison.differing()}


@pytest.fixture(scope="module")
def hanging():
    return compare_printed(paper_arm("hanging"))


@pytest.fixture(scope="module")
def upright():
    return compare_printed(paper_arm("upright"))


def test_hanging_reading(hanging):
    """Row 2's q̇_d1² term by sign, and the gravity terms of both rows (and of Λ)."""
    assert differing(hanging) == {
        ("Phi_d", 2, "dq_d1^2"),
        ("Phi_d", 1, "gravity"),
        ("Phi_d", 2, "gravity"),
        ("Lambda", 1, "gravity"),
    }
    terms = {(t.quantity, t.row, t.term): t for t in hanging.terms}
    assert terms["Phi_d", 2, "dq_d1^2"].derived == "s21"
    assert terms["Phi_d", 2, "dq_d1^2"].printed == "-s21"
    assert terms["Phi_d", 1, "gravity"].derived == "9.81 sin q1"
    assert terms["Phi_d", 1, "gravity"].printed == "-9.81 sin q1"
    assert terms["Phi_d", 1, "dq_d2^2"].derived == terms["Phi_d", 1, "dq_d2^2"].printed == "-s21"


def test_upright_reading(upright):
    """With the printed gravity sign only row 2's q̇_d1² term differs."""
    assert differing(upright) == {("Phi_d", 2, "dq_d1^2")}
    max_diff = {(t.quantity, t.row, t.term): t.max_difference for t in upright.terms}
    # derived +l1 l2 s21, printed −l2 s21: they differ by 2 s21, at most 2.
    assert 1.99 < max_diff["Phi_d", 2, "dq_d1^2"] <= 2.0 + 1e-12


def test_split_and_fit_are_exact(hanging, upright):
    for c in (hanging, upright):
        assert c.decomposition_residual < 1e-11
        assert c.fit_residual < 1e-11


@pytest.mark.parametrize("direction", ["hanging", "upright"])
def test_length_variant_shows_lambda_and_row1_depend_on_l1_eq_l2_eq_1(direction):
    """Λ agrees (upright) only because l1 = l2 = 1; so does row 1's q̇_d2² term."""
    variant = length_variant(paper_arm(direction))
    assert (variant.links[0].l, variant.links[1].l) != (1.0, 1.0)
    assert variant.links[0].l != variant.links[1].l
    found = differing(compare_printed(variant))
    assert ("Lambda", 1, "gravity") in found
    assert ("Phi_d", 1, "dq_d2^2") in found
    assert ("Phi_d", 2, "dq_d1^2") in found
    # The acceleration terms of the printed Φ_d and Λ carry the right lengths.
    assert not {t for t in found if t[2].startswith("ddq")}


def textbook_regressor(v, w, q, l1, l2, g):
    """Φ of the hanging point-mass arm, written from the textbook Lagrangian (θ = [m2])."""
    c21, s21 = ca.cos(q[1] - q[0]), ca.sin(q[1] - q[0])
    return ca.vertcat(
        l1**2 * v[0] + l1 * l2 * c21 * v[1] - l1 * l2 * s21 * w[1] ** 2 + g * l1 * ca.sin(q[0]),
        l1 * l2 * c21 * v[0] + l2**2 * v[1] + l1 * l2 * s21 * w[0] ** 2 + g * l2 * ca.sin(q[1]),
    )


def textbook_known_part(v, w, q, m1, l1, l2, g):
    return ca.vertcat(m1 * l1 * (l1 * v[0] + g * ca.sin(q[0])), 0 * v[1])


def test_comparator_finds_nothing_against_a_correct_form(monkeypatch):
    monkeypatch.setattr(paper_mod, "printed_regressor", textbook_regressor)
    monkeypatch.setattr(paper_mod, "printed_known_part", textbook_known_part)
    for arm in (paper_arm("hanging"), length_variant(paper_arm("hanging"))):
        c = compare_printed(arm)
        assert c.terms and not c.differing()


def test_decompose_recovers_a_known_polynomial():
    v, w, q = ca.SX.sym("v", 2), ca.SX.sym("w", 2), ca.SX.sym("q", 2)
    f = ca.vertcat(
        3 * ca.cos(q[0]) * v[1] + 2 * w[0] * w[1] - ca.sin(q[1]) * w[1] ** 2 + 5,
        ca.sin(q[1] - q[0]) * w[0] ** 2 + 7 * ca.cos(q[1]),
    )
    coefs = decompose(f, v, w)
    assert term_names(2) == ["ddq_d1", "ddq_d2", "dq_d1^2", "dq_d1 dq_d2", "dq_d2^2", "gravity"]
    at = ca.Function("c", [q], [coefs])(ca.DM([0.3, -1.1]))
    expected = np.array(
        [
            [0, 3 * np.cos(0.3), 0, 2, -np.sin(-1.1), 5],
            [0, 0, np.sin(-1.4), 0, 0, 7 * np.cos(-1.1)],
        ]
    )
    np.testing.assert_allclose(np.array(at), expected, atol=1e-14)
    gap = ca.Function("g", [v, w, q], [f - recompose(coefs, v, w)])
    assert float(ca.norm_inf(gap([1, 2], [3, -4], [0.5, 0.7]))) < 1e-13


def test_basis_and_formatting():
    assert basis_names(2) == ["1", "c21", "s21", "sin q1", "cos q1", "sin q2", "cos q2"]
    q = np.array([[0.2], [0.9]])
    np.testing.assert_allclose(
        basis_values(q)[0],
        [1, np.cos(0.7), np.sin(0.7), np.sin(0.2), np.cos(0.2), np.sin(0.9), np.cos(0.9)],
    )
    names = basis_names(2)
    assert format_combination([0, 0, -1, 0, 0, 0, 0], names, 1e-9) == "-s21"
    assert format_combination([2, 1, 0, -9.81, 0, 0, 1e-12], names, 1e-9) == (
        "2 + c21 - 9.81 sin q1"
    )
    assert format_combination([0] * 7, names, 1e-9) == "0"


def test_paper_form_detection():
    assert is_paper_form(paper_arm("hanging"))
    assert is_paper_form(paper_arm().with_parameters(m2=3.0))  # other values: same form
    from vatc.model import ArmDescription

    relative = ArmDescription(paper_arm().links, angles="relative")
    assert not is_paper_form(relative)
    assert not is_paper_form(ArmDescription(paper_arm().links, unknown=("m1",)))
    with pytest.raises(ValueError):
        compare_printed(relative)
