"""Certified constants: the paper arm's closed forms (docs/errata.md), a 3-link arm by sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.control import Trajectory
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.verification.constants import certify, compute_constants, objectives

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
