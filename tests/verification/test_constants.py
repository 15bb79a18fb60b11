"""Certified constants, both methods: the paper arm's closed forms and arms by dense evaluation.

The q-box method (matrix_bounds.py): every certified bound is checked against values the
functions attain (independent numpy evaluation: eigenvalues, SVDs, multilinear forms at
sampled points) and, for the paper arm, against the closed forms.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from vatc.control import Trajectory
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.verification import intervals as iv
from vatc.verification import matrix_bounds as mb
from vatc.verification import tensor_norm as tn
from vatc.verification.constants import (
    Budget,
    certify,
    certify_matrix,
    compute_constants,
    matrix_objectives,
    objectives,
)

CLOSED_FORMS = {
    "lambda_M": (21 + math.sqrt(401)) / 2,
    "lambda_m": (21 - math.sqrt(401)) / 2,
    "alpha_M": 10 * math.sqrt(2),
    "c1": 10.0,
    "c2": 10 * math.sqrt(2),
    "c_g": (1 + 10) * 9.81 * 1.0,
    "dqd": 2 * math.pi,  # A ω with A = 1, ω = 2π
    "ddqd": (2 * math.pi) ** 2,
}
ROUND = 1e-12  # attained values are floats at a point: allow rounding of the last bits


@pytest.fixture(scope="module")
def paper_constants():
    model = ManipulatorModel(paper_arm())
    return compute_constants(model, Trajectory.sine_cosine(1.0, 2 * math.pi), 10.0)


@pytest.mark.parametrize("name", sorted(CLOSED_FORMS))
def test_paper_constants_bracket_the_closed_forms(paper_constants, name):
    c = getattr(paper_constants, name)
    true = CLOSED_FORMS[name]
    if name == "lambda_m":  # an inf: certified below, attained above
        assert c.certified <= true <= c.attained * (1 + ROUND)
        assert c.certified >= 0.99 * true
    else:
        assert c.attained <= true * (1 + ROUND)
        assert true <= c.certified <= 1.01 * true
    assert c.converged


def test_paper_eta(paper_constants):
    v, w = 2 * math.pi, (2 * math.pi) ** 2
    eta = 10 * math.sqrt(2) * w + 10 * math.sqrt(2) * v**2 + 107.91
    c = paper_constants.eta
    assert c.attained <= eta * (1 + ROUND) and eta <= c.certified <= 1.01 * eta


def _three_link(angles: str) -> ManipulatorModel:
    return ManipulatorModel(
        ArmDescription(
            links=(
                Link.uniform_rod(2.0, 0.8),
                Link.uniform_rod(1.5, 0.6),
                Link(0.7, 0.4, 0.3, 0.01),
            ),
            angles=angles,
            gravity=9.81,
            unknown=("m3",),
        )
    )


def _unit(rng, n, count):
    u = rng.standard_normal((count, n))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _sampled(model: ManipulatorModel, count: int = 3000) -> dict[str, float]:
    """Independent estimates from the definitions (3)-(8): eigenvalues and difference quotients."""
    rng = np.random.default_rng(7)
    n = model.n
    qs = rng.uniform(-math.pi, math.pi, (count, n))
    eig = np.array([np.linalg.eigvalsh(model.M(q)) for q in qs])
    # Lipschitz quotients over short random steps (4), (7), (8)
    h = 1e-4
    steps = _unit(rng, n, count) * h
    ys, zs, ws = _unit(rng, n, count), _unit(rng, n, count), _unit(rng, n, count)
    alpha = max(
        np.linalg.norm(model.M(q + s) - model.M(q), 2) / h for q, s in zip(qs, steps, strict=False)
    )
    c1 = max(
        np.linalg.norm(model.C(q, y), 2) for q, y in zip(qs, ys, strict=False)
    )  # sup over unit z
    c2 = max(
        np.linalg.norm((model.C(q + s, z) - model.C(q, z)) @ w) / h
        for q, s, z, w in zip(qs, steps, zs, ws, strict=False)
    )
    cg = max(
        np.linalg.norm(model.g(q + s) - model.g(q)) / h for q, s in zip(qs, steps, strict=False)
    )
    return {
        "lambda_M": eig[:, -1].max(),
        "lambda_m": eig[:, 0].min(),
        "alpha_M": alpha,
        "c1": c1,
        "c2": c2,
        "c_g": cg,
    }


@pytest.mark.parametrize("angles", ["absolute", "relative"])
def test_three_link_constants_bracket_dense_sampling(angles):
    model = _three_link(angles)
    sampled = _sampled(model)
    for name, obj in objectives(model).items():
        c = certify(obj, budget=20000)
        s = sampled[name]
        if name == "lambda_m":
            assert c.certified <= c.attained and c.certified <= s * (1 + 1e-9)
        else:
            # the sampled quotients are within O(h) of values the sup bounds
            assert c.attained <= c.certified
            assert s <= c.certified * (1 + 1e-3), (name, s, c.certified)
            assert c.attained >= 0.97 * s, (name, c.attained, s)


def test_quintic_reference_bounds():
    """fmin/fmax (held ends) differentiate into a selector ratio the interpreter must bound."""
    from vatc.verification.constants import trajectory_objectives

    tr = Trajectory.quintic([0.0, 0.0], [1.0, 0.5], 2.0, 0.5)
    sampled = tr.speed_bounds(10.0, samples=200001)
    for k, (name, obj) in enumerate(trajectory_objectives(tr, 10.0).items()):
        c = certify(obj, extra_starts=0)
        assert c.converged, name
        assert sampled[k] * (1 - 1e-9) <= c.certified <= sampled[k] * 1.001
        assert c.attained <= c.certified


def test_flattenings_cover_every_grouping_once():
    assert tn.all_flattenings(2) == ((0,),)
    assert len(tn.all_flattenings(3)) == 3
    assert len(tn.all_flattenings(4)) == 7  # 4 singletons + 3 pairs up to transposition


def test_flattening_bounds_the_multilinear_form():
    rng = np.random.default_rng(3)
    t = rng.standard_normal((1, 3, 4, 2))
    reached = mb.lower_value(t, "norm")[0]
    for rows in tn.all_flattenings(3):
        norm = np.linalg.norm(tn.flatten(t, rows)[0], 2)
        assert reached <= norm * (1 + 1e-12)
    for _ in range(200):  # the form at random unit vectors never beats the power iteration
        u, v, w = (rng.standard_normal(k) for k in (3, 4, 2))
        u, v, w = (x / np.linalg.norm(x) for x in (u, v, w))
        assert np.einsum("ijk,i,j,k->", t[0], u, v, w) <= reached * (1 + 1e-12)


def test_eigenbasis_bound_holds_for_every_perturbation():
    rng = np.random.default_rng(4)
    for _ in range(20):
        n = int(rng.integers(2, 6))
        a = rng.standard_normal((n, n))
        a = a + a.T
        e = np.abs(rng.standard_normal((n, n))) * 10.0 ** rng.uniform(-4, 0)
        e = 0.5 * (e + e.T)
        bound = mb.eigenbasis_bound(a[None], e[None])[0]
        assert bound <= mb.eigenbasis_bound(a[None], e[None], weyl=False)[0] + 1e-15
        bound = max(bound, mb.eigenbasis_bound(a[None], e[None], weyl=True)[0])
        for _ in range(200):
            r = rng.uniform(-1, 1, (n, n)) * e
            r = 0.5 * (r + r.T)
            assert np.linalg.eigvalsh(a + r)[-1] <= bound


def _dense_tensor_norm(obj: mb.MatrixObjective, qs: np.ndarray) -> float:
    """max over sampled q of the tensor's multilinear norm (power iteration, many starts)."""
    t = np.array([np.array(obj.value_fn(q, obj.p_value)).ravel() for q in qs])
    t = t.reshape(len(qs), *obj.shape)
    if len(obj.shape) == 2 and obj.functional == "lmax":
        return float(np.max(np.linalg.eigvalsh(0.5 * (t + np.swapaxes(t, 1, 2)))[:, -1]))
    return float(np.max(mb.lower_value(t, obj.functional, sweeps=30)))


@pytest.mark.parametrize("angles", ["absolute", "relative"])
def test_three_link_q_box_bounds_bracket_dense_evaluation(angles):
    model = _three_link(angles)
    sampled = _sampled(model, count=1500)
    scalars = objectives(model)
    qs = np.random.default_rng(5).uniform(-math.pi, math.pi, (1500, 3))
    for name, matrix in matrix_objectives(model).items():
        c = certify_matrix(matrix, scalars[name], rtol=1e-2, budget=20000)
        dense = _dense_tensor_norm(matrix, qs)
        if name == "lambda_m":  # matrix = −M: dense = sup(−λmin)
            assert c.certified <= -dense * (1 - 1e-12) and c.certified <= c.attained
            assert c.certified <= sampled[name] * (1 + 1e-9)
        else:
            assert c.attained <= c.certified, name
            assert dense <= c.certified * (1 + 1e-12), (name, dense, c.certified)
            assert sampled[name] <= c.certified * (1 + 1e-3), name
            assert c.attained >= 0.97 * max(dense, sampled[name]), (name, c.attained)
        assert c.method == "q-box"


def test_paper_arm_q_box_brackets_the_closed_forms():
    """The q-box method forced on the two-link arm: the closed forms of the paper arm."""
    model = ManipulatorModel(paper_arm())
    scalars = objectives(model)
    for name, matrix in matrix_objectives(model).items():
        c = certify_matrix(matrix, scalars[name], rtol=1e-3, budget=50000)
        true = CLOSED_FORMS[name]
        assert c.converged, name
        if name == "lambda_m":
            assert 0.99 * true <= c.certified <= true <= c.attained * (1 + 1e-12)
        else:
            assert c.attained <= true * (1 + 1e-12) <= c.certified * (1 + 1e-12) <= 1.01 * true


def test_unconverged_lower_bound_stays_a_lower_bound():
    """Stopped at a tiny budget, λm's certified value is ≤ the true inf (never overstated)."""
    model = ManipulatorModel(
        ArmDescription(
            links=tuple(
                Link.uniform_rod(m, l) for m, l in ((5, 0.6), (3, 0.5), (2, 0.4), (1, 0.3))
            ),
            unknown=("m4",),
        )
    )
    matrix = matrix_objectives(model)["lambda_m"]
    c = certify_matrix(matrix, objectives(model)["lambda_m"], rtol=1e-3, budget=500)
    qs = np.random.default_rng(6).uniform(-math.pi, math.pi, (3000, 4))
    dense = min(np.linalg.eigvalsh(model.M(q))[0] for q in qs)
    assert not c.converged
    assert c.certified <= c.attained <= dense * (1 + 1e-12) or c.certified <= dense
    assert c.certified <= dense


def _four_link() -> ManipulatorModel:
    links = tuple(Link.uniform_rod(m, l) for m, l in ((5, 0.6), (3, 0.5), (2, 0.4), (1, 0.3)))
    return ManipulatorModel(ArmDescription(links=links, unknown=("m4",)))


def _dense_least_eigenvalue(model: ManipulatorModel, seed: int) -> float:
    """min over q of λmin M(q): 6000 uniform points, then 4000 near the best 40 of them."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(-math.pi, math.pi, (6000, model.n))
    values = np.array([np.linalg.eigvalsh(model.M(q))[0] for q in qs])
    best = qs[np.argsort(values)[:40]]
    near = best[rng.integers(0, 40, 4000)] + rng.normal(0.0, 0.05, (4000, model.n))
    return float(min(values.min(), min(np.linalg.eigvalsh(model.M(q))[0] for q in near)))


@pytest.mark.parametrize("arm", ["3-absolute", "3-relative", "4-absolute"])
def test_lambda_m_q_box_below_dense_minimum(arm):
    """λm{M} by the q-box method (second-order remainder, eigenbasis bound, q ↦ −q):
    converged at the default budget, ≤ a dense sampled minimum and within 2 % of it."""
    model = _four_link() if arm == "4-absolute" else _three_link(arm.split("-")[1])
    matrix = matrix_objectives(model)["lambda_m"]
    c = certify_matrix(
        matrix, objectives(model)["lambda_m"], rtol=1e-2, budget=Budget().boxes_for("q-box")
    )
    dense = _dense_least_eigenvalue(model, seed=11)
    assert c.converged
    assert 0 < c.certified <= dense
    assert c.certified >= 0.98 * dense


def test_even_in_is_structural_and_sound():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p")
    cases = {
        "even": (ca.vertcat(p * ca.cos(x[0] - x[1]), ca.cos(2 * x[2]) * ca.sin(p)), True),
        "square": ((x[0] - 3 * x[2]) ** 2, True),
        "odd": (ca.sin(x[0] - x[1]), False),
        "offset": (ca.cos(x[0] - x[1] + 1.0), False),
        "parameter offset": (ca.cos(x[0] + p), False),
        "linear output": (x[0] + ca.cos(x[1]), False),
    }
    rng = np.random.default_rng(2)
    for name, (expr, expected) in cases.items():
        f = ca.Function(name.replace(" ", "_"), [x, p], [expr])
        assert iv.even_in(f, 0, range(3)) is expected, name
        if expected:
            for _ in range(20):
                xv, pv = rng.uniform(-3, 3, 3), rng.uniform(-3, 3)
                assert np.allclose(f(xv, pv).full(), f(-xv, pv).full(), rtol=0, atol=1e-12)
    # the mass matrix of planar arms with absolute angles is even; ∂M (αM) is odd
    matrices = matrix_objectives(_four_link())
    assert iv.even_in(matrices["lambda_m"].value_fn, 0, range(4))
    assert not iv.even_in(matrices["alpha_M"].value_fn, 0, range(4))
    assert matrices["lambda_m"].lower[3] == 0.0  # halved by the symmetry
    assert matrices["alpha_M"].lower[3] < 0.0


def test_budget_parsing_and_defaults():
    assert Budget().boxes_for("exact") == 200_000
    assert Budget().boxes_for("q-box") == 150_000
    assert Budget(boxes=7).boxes_for("q-box") == 7
    # the default also limits the time (an unconvergeable arm ends with a verdict)
    assert Budget().time_limit() == 600.0
    assert Budget(boxes=7).time_limit() is None
    assert Budget(seconds=30.0).time_limit() == 30.0
    assert "600 s" in Budget().describe()
