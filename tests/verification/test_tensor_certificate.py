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
        _assert_between_truth_and_flattening(t, tc.groupings(shape), _hopm(t, 40, seed))


def _assert_between_truth_and_flattening(t, groupings, truth):
    """Each grouping's certified value lies above the norm (power iteration) and, S = 0 (or
    S_a = S_b = 0) being the grouping's own flattening, never above that flattening."""
    for g in groupings:
        _, value = tc.certify_points(t[None], g)
        assert value[0] >= truth * (1 - 1e-12)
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
    s = tc.descend(tc.gram(f), tc.Grouping((), (m1, m2)), iterations=30)[0]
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


@pytest.mark.parametrize(("shape", "seed"), [((3, 3, 3, 3), 8), ((2, 3, 4, 3), 9)])
def test_two_sided_bound_between_power_iteration_and_the_flattening(shape, seed):
    rng = np.random.default_rng(seed)
    options = tc.two_sided_groupings(shape)
    assert len(options) == 3  # the three pairings of four axes, axis 0 on the row side
    for _ in range(3):
        t = rng.standard_normal(shape)
        _assert_between_truth_and_flattening(t, options, _hopm(t, 60, seed))


def test_two_sided_meets_a_rank_one_four_tensor():
    rng = np.random.default_rng(10)
    vs = [rng.standard_normal(3) for _ in range(4)]
    t = np.einsum("i,j,k,l->ijkl", *vs)
    exact = math.prod(float(np.linalg.norm(v)) for v in vs)
    for g in tc.two_sided_groupings(t.shape):
        _, value = tc.certify_points(t[None], g)
        assert exact <= value[0] <= exact * (1 + 1e-7)
    # both kinds meet it: the cheaper one-sided grouping is the one chosen
    chosen = tc.best_grouping(t)
    assert chosen is not None and not chosen.two_sided


def test_two_sided_quadratic_form_on_products_is_exact():
    """[a; b]ᵀ H [a; b] = 2 aᵀ F b for products a = y ⊗ v, b = w ⊗ z, in exact rational
    arithmetic on the floats of H = [[S_a, F], [Fᵀ, S_b]]: each side's certificate vanishes
    on its products, and H differs from the flattening's dilation by a block diagonal."""
    rng = np.random.default_rng(11)
    shape = (2, 3, 3, 2)
    t = rng.standard_normal(shape)
    g = tc.Grouping((0, 1), shape, two_sided=True)
    f = g.matrix(t[None])
    s, _ = tc.certify_points(t[None], g)
    h = g.base(f) + s
    r, m = f.shape[1], f.shape[2]
    assert np.array_equal(h[0, :r, r:], f[0]) and np.array_equal(h[0, r:, :r], f[0].T)
    for part, (f1, f2) in ((slice(None, r), g.rows), (slice(r, None), (g.m1, g.m2))):
        block = s[0, part, part]
        assert np.abs(block).max() > 1e-3  # a real certificate on both sides
        assert np.array_equal(block, block.T)
        assert np.array_equal(tc.partial_transpose(block[None], f1, f2)[0], -block)
    exact_h = [[Fraction(float(x)) for x in row] for row in h[0]]
    exact_f = [[Fraction(float(x)) for x in row] for row in f[0]]
    for _ in range(3):
        y, v, w, z = (rng.standard_normal(k) for k in shape)
        a = [Fraction(float(p)) * Fraction(float(q)) for p in y for q in v]
        b = [Fraction(float(p)) * Fraction(float(q)) for p in w for q in z]
        x = a + b
        form = sum(x[i] * exact_h[i][j] * x[j] for i in range(r + m) for j in range(r + m))
        bilinear = sum(a[i] * exact_f[i][j] * b[j] for i in range(r) for j in range(m))
        assert form == 2 * bilinear
    # and not on every vector: the diagonal blocks are not zero off the products
    u = rng.standard_normal(r)
    assert abs(u @ s[0, :r, :r] @ u) > 1e-6


def test_paper_arm_c2_through_the_two_sided_certificate():
    """c2 = 10√2 (the closed form): each two-sided grouping meets it, and on a box about
    q = 0 (the corners of q2 ± 0.1, a remainder) the bound is 10√2 cos 0.1 + ‖E‖."""
    _, c2 = _paper_arrays(0.0, 0.0)
    exact = 10.0 * math.sqrt(2.0)
    corners = np.stack([_paper_arrays(0.0, d)[1] for d in (-0.1, 0.1)])
    rem = np.full((1, 2, 2, 2, 2), 1e-3)
    for g in tc.two_sided_groupings(c2.shape):
        s, value = tc.certify_points(c2[None], g)
        assert exact <= value[0] <= exact * (1 + 1e-9)
        bound = tc.certificate_bound(corners[None], rem, s, g)[0]
        # ‖E‖_σ ≤ ‖flat E‖_F = 4·1e-3 (the least flattening of the constant 2×2×2×2 E)
        box = exact * math.cos(0.1) + 4e-3
        assert box <= bound <= box * (1 + 1e-9)


@pytest.fixture(scope="module")
def relative_4link_c2() -> tt.TrigTensor:
    model = model_of(load_scenario("study-4link", ["model.angles=relative"]).model)
    return trig_tensors(model, sums=True)["c2"]


def test_relative_4link_c2_gap_closed_by_the_two_sided_certificate(relative_4link_c2):
    """At c2's maximiser q = 0 of the relative-angle 4-link arm the one-sided certificates
    stay ≥ 3 % above the norm (power iteration), the two-sided within 0.05 %, and the
    trig q-box enclosure chooses a two-sided grouping."""
    c2 = relative_4link_c2
    t = c2.array.values(np.zeros((c2.array.d, 1))).reshape(1, *c2.shape)
    truth = max(_hopm(t[0], starts=40, seed=12), float(lower_value(t, "norm", sweeps=40)[0]))
    one = min(tc.certify_points(t, g)[1][0] for g in tc.groupings(c2.shape) if not g.two_sided)
    two = min(tc.certify_points(t, g)[1][0] for g in tc.two_sided_groupings(c2.shape))
    assert one > 1.03 * truth
    assert truth <= two <= 1.0005 * truth
    enclosure = tt._Enclosure(c2, rtol=1e-2)
    assert enclosure.grouping is not None and enclosure.grouping.two_sided
