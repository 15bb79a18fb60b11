"""The tight tensor norm (tensor_norm.py) and the q-box method's cone search (matrix_bounds.py).

Each bound is checked against an independent dense evaluation: higher-order power iteration
from many random starts on every corner array (the sup of a norm over their hull is at a
corner), and, on the relative-angle arms, the definitions (5), (7) themselves (σmax of
C(q, y), central differences of C(q, z)w) at sampled configurations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.model import ArmDescription, Link, ManipulatorModel
from vatc.verification import matrix_bounds as mb
from vatc.verification import tensor_norm as tn
from vatc.verification.constants import matrix_objectives


def _hopm(t: np.ndarray, starts: int = 40, seed: int = 0) -> float:
    """max over random starts of higher-order power iteration: a value ‖t‖_σ takes."""
    rng = np.random.default_rng(seed)
    order, best = t.ndim, 0.0
    for _ in range(starts):
        vs = [rng.standard_normal(t.shape[a]) for a in range(order)]
        vs = [v / np.linalg.norm(v) for v in vs]
        for _ in range(100):
            for a in range(order):
                x = t
                for k in reversed(range(order)):
                    if k != a:
                        x = np.moveaxis(x, k, -1) @ vs[k]
                vs[a] = x / np.linalg.norm(x)
        x = t
        for k in reversed(range(order)):
            x = np.moveaxis(x, k, -1) @ vs[k]
        best = max(best, abs(float(x)))
    return best


def _boxes(order: int, n: int, seed: int, spread: float = 0.05) -> tuple:
    """Three boxes of two corner arrays each (T ± spread·D), a small remainder, the centre."""
    rng = np.random.default_rng(seed)
    centre = rng.standard_normal((3, *(n,) * order))
    step = spread * rng.standard_normal((3, *(n,) * order))
    vertices = np.stack([centre - step, centre + step], axis=1)
    remainder = 1e-3 * np.abs(rng.standard_normal((3, *(n,) * order)))
    return vertices, remainder, centre


@pytest.mark.parametrize(("order", "n"), [(3, 4), (3, 5), (4, 3)])
def test_bound_above_power_iteration_below_the_flattenings(order, n):
    vertices, remainder, centre = _boxes(order, n, seed=order * 10 + n)
    rtol = 1e-2
    res = tn.tensor_norm_bound(vertices, remainder, centre=centre, rtol=rtol, cone_budget=8000)
    flat = tn.flattening_bound(vertices, remainder)
    rem = tn.remainder_norm(remainder)
    for b in range(3):
        dense = max(_hopm(vertices[b, v]) for v in range(2))
        assert dense <= res.upper[b] <= flat[b]
        if (order, n) == (3, 4):  # converged: within rtol of the corners' value, plus ‖R‖_σ
            assert res.upper[b] <= (dense + rem[b]) * (1 + rtol) * (1 + 1e-9)
        assert res.centre_value[b] <= _hopm(centre[b]) * (1 + 1e-12)
    assert res.cones > 0
    assert np.any(flat > res.upper * (1 + 1e-2))  # the flattenings alone are loose here


def test_exact_in_the_limit_about_a_rank_one_tensor():
    """Boxes shrinking about a ⊗ b ⊗ c: the bound tends to |a||b||c| (to the tolerance)."""
    rng = np.random.default_rng(4)
    a, b, c = (rng.standard_normal(4) for _ in range(3))
    t0 = np.einsum("i,j,k->ijk", a, b, c)
    norm = float(np.linalg.norm(a) * np.linalg.norm(b) * np.linalg.norm(c))
    d = rng.standard_normal((4, 4, 4))
    excess = []
    for eps in (1e-1, 1e-2, 1e-3):
        vertices = np.stack([t0 - eps * d, t0 + eps * d])[None]
        remainder = eps * eps * np.ones((1, 4, 4, 4))
        res = tn.tensor_norm_bound(vertices, remainder, centre=t0[None], rtol=1e-6)
        assert res.upper[0] >= norm
        excess.append(res.upper[0] / norm - 1)
    assert excess[-1] < 2e-3 and excess[0] > excess[1] > excess[2]


def test_cone_bound_holds_at_random_unit_vectors_of_its_cones():
    """cone_bound ≥ ‖T_v(y, ·, ·)‖₂ for unit y sampled in the cone, at every corner."""
    vertices, remainder, centre = _boxes(3, 4, seed=8)
    rng = np.random.default_rng(9)
    rem = tn.remainder_norm(remainder)
    for _ in range(40):
        face = rng.integers(4, size=(3, 1))
        width = 10.0 ** rng.uniform(-2, 0.3)
        mid = rng.uniform(-1, 1, (3, 1, 3))
        lo, hi = np.clip(mid - width / 2, -1, 1), np.clip(mid + width / 2, -1, 1)
        ub, found = tn.cone_bound(vertices, rem, face, lo, hi, centre=centre)
        for b in range(3):
            u = rng.uniform(lo[b, 0], hi[b, 0], (100, 3))
            y = np.insert(u, face[b, 0], 1.0, axis=1)
            y /= np.linalg.norm(y, axis=1, keepdims=True)
            for v in range(2):
                values = np.linalg.norm(np.einsum("kij,sk->sij", vertices[b, v], y), 2, axis=(1, 2))
                assert values.max() <= ub[b]
            assert found[b] <= ub[b]


def _arm(n: int) -> ManipulatorModel:
    links = [Link.uniform_rod(2.0 - 0.4 * k, 0.8 - 0.15 * k) for k in range(n - 1)]
    links.append(Link(0.7, 0.4, 0.3, 0.01))
    description = ArmDescription(
        links=tuple(links), angles="relative", gravity=9.81, unknown=(f"m{n}",)
    )
    return ManipulatorModel(description)


def _dense(model: ManipulatorModel, name: str, count: int, seed: int) -> float:
    """sup of (5) or (7) from the definitions at sampled q: σmax of C(q, y) over sampled
    unit y; central differences of C(q, z)w along sampled unit steps (unit z, w)."""
    rng = np.random.default_rng(seed)
    n = model.n
    unit = rng.standard_normal((count, 3, n))
    unit /= np.linalg.norm(unit, axis=2, keepdims=True)
    qs = rng.uniform(-math.pi, math.pi, (count, n))
    if name == "c1":
        return max(
            float(np.linalg.norm(model.C(q, u[0]), 2)) for q, u in zip(qs, unit, strict=True)
        )
    h = 1e-5
    return max(
        float(np.linalg.norm((model.C(q + h * u[0], u[1]) - model.C(q - h * u[0], u[1])) @ u[2]))
        / (2 * h)
        for q, u in zip(qs, unit, strict=True)
    )


def test_three_link_relative_c1_cones_close_the_flattening_gap():
    model = _arm(3)
    obj = matrix_objectives(model)["c1"]
    flat = mb.maximize_matrix(obj, rtol=1e-2, budget=50_000)
    cones = mb.maximize_matrix(obj, rtol=1e-2, budget=100_000, cones=True)
    qs = np.random.default_rng(3).uniform(-math.pi, math.pi, (1500, 3))
    t = np.array([np.array(obj.value_fn(q, obj.p_value)).ravel() for q in qs])
    dense = max(_hopm(x.reshape(obj.shape), starts=4, seed=k) for k, x in enumerate(t[:300]))
    dense = max(dense, float(np.max(mb.lower_value(t.reshape(-1, *obj.shape), "norm", 30))))
    dense = max(dense, _dense(model, "c1", 1500, 5))
    assert cones.converged and flat.converged
    assert dense <= cones.upper <= flat.upper
    assert cones.upper <= cones.attained * (1 + 1e-2) * (1 + 1e-9)
    assert cones.upper <= dense * 1.02  # the flattening stays ≥ 4 % above (its method gap)
    assert flat.upper >= dense * 1.04


@pytest.mark.parametrize(("n", "name"), [(3, "c2"), (4, "c1"), (4, "alpha_M")])
def test_cone_search_stopped_early_still_bounds_the_definitions(n, name):
    model = _arm(n)
    obj = matrix_objectives(model)[name]
    res = mb.maximize_matrix(obj, rtol=1e-2, budget=3000, cones=True)
    if name == "alpha_M":
        rng = np.random.default_rng(6)
        h = 1e-5
        dense = 0.0
        for _ in range(1500):
            q, s = rng.uniform(-math.pi, math.pi, n), rng.standard_normal(n)
            s /= np.linalg.norm(s)
            diff = (model.M(q + h * s) - model.M(q - h * s)) / (2 * h)
            dense = max(dense, float(np.linalg.norm(diff, 2)))
    else:
        dense = _dense(model, name, 1500, 7)
    assert res.attained <= res.upper
    assert dense <= res.upper * (1 + 1e-6), (dense, res.upper)
