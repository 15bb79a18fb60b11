"""The rank-one certificate of a tensor's norm (tensor_certificate.py) and its use by the trig
q-box method (trig_tensor.py).

Each bound is checked against independent values: higher-order power iteration from many
random starts (a value the norm takes), closed forms (rank-one tensors, the paper arm's
c1 = 10 and c2 = 10√2), the UR5's attained c1, and exact rational arithmetic for the
certificate's defining property.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from tests.verification.test_tensor_norm import _hopm
from vatc.model import model_of
from vatc.scenarios import load_scenario
from vatc.verification import tensor_certificate as tc
from vatc.verification import trig_tensor as tt
from vatc.verification.constants import trig_tensors
from vatc.verification.matrix_bounds import lower_value
from vatc.verification.tensor_norm import all_flattenings, least_flattening

UR5_C1_ARGMAX = np.array([-2.3991, 0.0828, 3.1544, 1.6173, 2.8901])
UR5_C1_ATTAINED = 2.5562664


def _flattening(t: np.ndarray) -> float:
    return float(least_flattening("norm", t[None], all_flattenings(t.ndim))[0][0])


@pytest.mark.parametrize(("shape", "seed"), [((4, 4, 4), 1), ((3, 5, 4), 2), ((3, 3, 3, 3), 3)])
def test_bound_above_power_iteration_and_below_the_flattening(shape, seed):
    rng = np.random.default_rng(seed)
    for _ in range(3):
        t = rng.standard_normal(shape)
        truth = _hopm(t, starts=40, seed=seed)
        for g in tc.groupings(shape):
            _, value = tc.certify_points(t[None], g)
            assert value[0] >= truth * (1 - 1e-12)
            # S = 0 is the grouping's own flattening: the certificate is never worse
            own = least_flattening("norm", t[None], (g.others,))[0][0]
            assert value[0] <= own * (1 + 1e-9)


def test_rank_one_tensor_is_met_exactly():
    """‖a ⊗ b ⊗ c‖_σ = |a||b||c|: the bound must lie above it (rounding up) and within 1e-7."""
    rng = np.random.default_rng(4)
    a, b, c = (rng.standard_normal(5) for _ in range(3))
    t = np.einsum("i,j,k->ijk", a, b, c)
    exact = np.linalg.norm(a) * np.linalg.norm(b) * np.linalg.norm(c)
    for g in tc.groupings(t.shape):
        _, value = tc.certify_points(t[None], g)
        assert exact <= value[0] <= exact * (1 + 1e-7)


def test_certificate_vanishes_on_products_exactly():
    """bᵀSb = 0 for b = w ⊗ z, in exact rational arithmetic on S's float entries."""
    rng = np.random.default_rng(5)
    m1, m2 = 3, 4
    f = rng.standard_normal((1, 5, m1 * m2))
    s = tc.optimise(tc.gram(f), m1, m2, iterations=30)[0]
    assert np.abs(s).max() > 1e-3  # a real certificate, not zeros
    assert np.array_equal(s, s.T)
    assert np.array_equal(tc.partial_transpose(s[None], m1, m2)[0], -s)
    exact = [[Fraction(float(x)) for x in row] for row in s]
    for _ in range(5):
        w, z = rng.standard_normal(m1), rng.standard_normal(m2)
        b = [Fraction(float(wa)) * Fraction(float(zb)) for wa in w for zb in z]
        total = sum(b[i] * exact[i][j] * b[j] for i in range(m1 * m2) for j in range(m1 * m2))
        assert total == 0
    # and not on every vector: S is not zero on the whole space
    v = rng.standard_normal(m1 * m2)
    assert abs(v @ s @ v) > 1e-6


def _paper_arrays(q1: float, q2: float, m2: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """C(q, y) = m2 sin(q2 − q1)[[0, −y2], [y1, 0]] of the paper arm: c1's T[k, i, j] and
    c2's T[k, l, i, j] = ∂_l C(q, e_k)_ij (closed forms, docs/errata.md)."""
    e = np.array([[[0.0, 0.0], [1.0, 0.0]], [[0.0, -1.0], [0.0, 0.0]]])  # C(q, e_k) / (m2 s)
    s, c = math.sin(q2 - q1), math.cos(q2 - q1)
    c1 = m2 * s * e
    c2 = m2 * c * np.stack([-e, e], axis=1)  # ∂/∂q1 sin(q2 − q1) = −cos, ∂/∂q2 = cos
    return c1, c2


def test_paper_arm_closed_forms_through_the_certificate():
    c1, _ = _paper_arrays(0.0, math.pi / 2)
    _, c2 = _paper_arrays(0.0, 0.0)
    for t, exact in ((c1, 10.0), (c2, 10.0 * math.sqrt(2.0))):
        g = tc.best_grouping(t)
        assert g is not None
        _, value = tc.certify_points(t[None], g)
        assert exact <= value[0] <= exact * (1 + 1e-9)
    # a box about c1's maximiser: the corners of q2 ± 0.1 and a remainder
    corners = np.stack([_paper_arrays(0.0, math.pi / 2 + d)[0] for d in (-0.1, 0.1)])
    rem = np.full((1, 2, 2, 2), 1e-3)
    g = tc.best_grouping(c1)
    s, _ = tc.certify_points(c1[None], g)
    bound = tc.certificate_bound(corners[None], rem, s, g)[0]
    # the corners' norm 10 cos 0.1 (both), plus ‖E‖ ≤ ‖flat E‖_F = 2√2·1e-3
    exact = 10.0 * math.cos(0.1) + 2 * math.sqrt(2.0) * 1e-3
    assert exact <= bound <= exact * (1 + 1e-9)


@pytest.fixture(scope="module")
def ur5_c1() -> tt.TrigTensor:
    return trig_tensors(model_of(load_scenario("ur5").model))["c1"]


def test_ur5_c1_certificate_meets_the_attained_value(ur5_c1):
    t = ur5_c1.array.values(UR5_C1_ARGMAX[:, None]).reshape(1, *ur5_c1.shape)
    attained = float(lower_value(t, "norm", sweeps=40)[0])
    assert attained == pytest.approx(UR5_C1_ATTAINED, rel=1e-6)
    assert _flattening(t[0]) > 1.15 * attained  # the flattening's looseness, 18 %
    g = tc.best_grouping(t[0])
    _, value = tc.certify_points(t, g)
    assert attained <= value[0] <= attained * (1 + 1e-3)


def test_ur5_c1_box_bound_with_certificate(ur5_c1):
    """On a small box about the maximiser: the certified bound ≤ the flattening's, ≥ the norm
    at random points of the box, and within 2 % of the attained value."""
    r = 0.02
    lo, hi = (UR5_C1_ARGMAX - r)[:, None], (UR5_C1_ARGMAX + r)[:, None]
    cert = tt._Enclosure(ur5_c1, rtol=1e-2)
    flat = tt._Enclosure(ur5_c1, rtol=1e-2, certificates=False)
    upper, reached, pointwise, _ = cert(lo, hi)
    upper_flat, _, pointwise_flat, _ = flat(lo, hi)
    assert upper[0] < 0.9 * upper_flat[0]
    assert pointwise[0] < 0.9 * pointwise_flat[0]
    rng = np.random.default_rng(6)
    q = rng.uniform(lo, hi, (5, 200))
    values = ur5_c1.array.values(q).reshape(-1, *ur5_c1.shape)
    inside = lower_value(values, "norm", sweeps=20)
    assert inside.max() <= upper[0]
    assert reached[0] <= upper[0]
    assert upper[0] <= 1.02 * UR5_C1_ATTAINED


def test_pool_certificates_depend_on_the_cell_alone(ur5_c1):
    """The same boxes in another order (and another enclosure) get the same bounds."""
    rng = np.random.default_rng(7)
    c = UR5_C1_ARGMAX[:, None] + rng.uniform(-0.1, 0.1, (5, 6))
    lo, hi = c - 0.01, c + 0.01
    a = tt._Enclosure(ur5_c1, rtol=1e-2)
    b = tt._Enclosure(ur5_c1, rtol=1e-2)
    first = a(lo, hi)[0]
    b(lo[:, ::-1], hi[:, ::-1])
    second = b(lo, hi)[0]
    np.testing.assert_array_equal(first, second)
