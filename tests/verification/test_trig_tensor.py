"""The ``trig q-box`` method (αM, c1, c2, cg from exact trig polynomials) against independent
evaluation.

The arrays derived from M's and g's coefficients must be the model's own ∂M, C, ∂C, ∂g; the
expansion's remainder bound must hold at random points of boxes; the certified bounds must
hold against dense Pinocchio evaluation (its Coriolis matrix, its gravity derivatives and
finite differences of its M and C) on random URDF chains and the UR5.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from vatc.model import ArmDescription, Link, ManipulatorModel, model_of
from vatc.verification import trig_polynomial as tp
from vatc.verification.constants import (
    certify_matrix,
    matrix_objectives,
    objectives,
    trig_tensors,
)
from vatc.verification.trig_tensor import METHOD, certify_tensor

pin = pytest.importorskip("pinocchio")

from tests.model.test_urdf import _pin_q  # noqa: E402
from tests.verification.test_urdf_bounds import random_chain  # noqa: E402

DENSE = 1000  # configurations of the independent evaluation
H = 1e-5  # central differences of Pinocchio's M and C


def _relative_arm() -> ManipulatorModel:
    links = (Link.uniform_rod(3.0, 0.5), Link.uniform_rod(2.0, 0.4), Link(0.7, 0.4, 0.3, 0.01))
    return ManipulatorModel(ArmDescription(links=links, angles="relative", unknown=("m3",)))


def _models(tmp_path) -> list[ManipulatorModel]:
    return [model_of(random_chain(tmp_path, n, seed)[0]) for n, seed in ((3, 41), (4, 42))] + [
        _relative_arm()
    ]


def test_degree_walk_counts_sums_of_angles_only_when_asked():
    q = ca.SX.sym("q", 3)
    exprs = [
        ca.cos(q[0] + q[1] - q[2] + 0.3),  # ±1 per joint: degree 1 in each
        ca.sin(-q[0] + q[1]) * ca.cos(q[0]),  # products of sums add degrees
        ca.cos(2 * q[0]),  # a coefficient 2: not applicable
        ca.sin(q[0] + q[0]),  # likewise
    ]
    f = ca.Function("f", [q], [ca.vertcat(*exprs)])
    deg = tp.trig_degrees(f, 0, sums=True)
    assert deg[0].tolist() == [1, 1, 1]
    assert deg[1].tolist() == [2, 1, 0]
    assert deg[2, 0] >= tp._UNBOUNDED and deg[3, 0] >= tp._UNBOUNDED
    plain = tp.trig_degrees(f, 0)  # the default: sin/cos of a bare joint angle only
    assert plain[0].min() >= tp._UNBOUNDED and plain[1, 1] >= tp._UNBOUNDED
    assert plain[1, 2] == 0


def test_derived_arrays_are_the_models(tmp_path):
    """∂M, C, ∂C, ∂g from the coefficients = the model's own arrays (CasADi AD), 1e-10."""
    rng = np.random.default_rng(5)
    for model in _models(tmp_path):
        tensors = trig_tensors(model, sums=True)
        assert set(tensors) == {"alpha_M", "c1", "c2", "c_g"}
        mats = matrix_objectives(model)
        for name, t in tensors.items():
            q = rng.uniform(-np.pi, np.pi, (model.n, 30))
            mine = t.array.values(q[t.array.active])
            ref = np.array(
                [
                    np.array(mats[name].value_fn(q[:, b], mats[name].p_value)).ravel()
                    for b in range(30)
                ]
            )
            assert np.abs(ref).max() > 0.1  # a real array, not zeros against zeros
            np.testing.assert_allclose(mine, ref, atol=1e-10)
            assert np.all(t.array.coef_err < 1e-6)


@pytest.mark.parametrize("radius", [0.05, 0.4, np.pi / 4, 1.2])
def test_remainder_bound_holds_on_boxes(tmp_path, radius):
    rng = np.random.default_rng(int(radius * 100))
    worst = 0.0
    for model in _models(tmp_path):
        mats = matrix_objectives(model)
        for name, t in trig_tensors(model, sums=True).items():
            arr = t.array
            beta = np.array(list(itertools.product(range(3), repeat=arr.d)))
            for _ in range(10):
                c = rng.uniform(-np.pi, np.pi, (arr.d, 1))
                terms, e, _ = arr.expand_entries(c - radius, c + radius)
                q0 = np.zeros(model.n)
                q0[arr.active] = c[:, 0]
                delta = rng.uniform(-radius, radius, arr.d)
                q = q0.copy()
                q[arr.active] += delta
                phi = np.stack([np.ones_like(delta), np.sin(delta), 1 - np.cos(delta)])
                mono = np.prod(phi[beta, np.arange(arr.d)], axis=1)
                approx = mono @ terms[0]
                exact = np.array(mats[name].value_fn(q, mats[name].p_value)).ravel()
                diff = np.abs(exact - approx)
                # an entry the walk proves constant has e = 0: it must then be exact
                exact_zero = np.where(diff > 0, np.inf, 0.0)
                ratio = np.where(e[0] > 0, diff / np.maximum(e[0], 1e-300), exact_zero)
                worst = max(worst, float(ratio.max()))
    assert 0 < worst <= 1.0


def _norm_lower(t: np.ndarray, sweeps: int = 25) -> np.ndarray:
    """Per tensor of the batch t (B, …): |T(u, v, …)| at unit vectors found by higher-order
    power iteration, a value of the multilinear form (≤ its spectral norm)."""
    order = t.ndim - 1
    if order == 2:
        return np.linalg.norm(t, 2, axis=(1, 2))
    letters = "ijkl"[:order]
    vs = [
        np.linalg.svd(
            np.moveaxis(t, 1 + a, 1).reshape(t.shape[0], t.shape[1 + a], -1), full_matrices=False
        )[0][:, :, 0]
        for a in range(order)
    ]
    value = np.zeros(t.shape[0])
    for _ in range(sweeps):
        for a in range(order):
            others = [b for b in range(order) if b != a]
            spec = f"z{letters}," + ",".join(f"z{letters[b]}" for b in others) + f"->z{letters[a]}"
            x = np.einsum(spec, t, *[vs[b] for b in others], optimize=True)
            value = np.linalg.norm(x, axis=1)
            vs[a] = x / np.maximum(value, 1e-300)[:, None]
    return value


def _pin_arrays(pm, q: np.ndarray) -> dict[str, np.ndarray]:
    """Pinocchio's ∂M (differences of its M), C(q, e_k), ∂C (differences), ∂g at q."""
    n = q.size
    data = pm.createData()

    def mass(x: np.ndarray) -> np.ndarray:
        m = pin.crba(pm, data, _pin_q(pm, x))
        return np.triu(m) + np.triu(m, 1).T

    def coriolis(x: np.ndarray) -> np.ndarray:  # [k, i, j] = C(x, e_k)_ij
        return np.array(
            [pin.computeCoriolisMatrix(pm, data, _pin_q(pm, x), e).copy() for e in np.eye(n)]
        )

    eye = np.eye(n)
    dm = np.array([(mass(q + H * e) - mass(q - H * e)) / (2 * H) for e in eye])  # [k, i, j]
    dc = np.array([(coriolis(q + H * e) - coriolis(q - H * e)) / (2 * H) for e in eye])
    return {
        "alpha_M": dm,
        "c1": coriolis(q),
        "c2": dc,  # [l, k, i, j]
        "c_g": pin.computeGeneralizedGravityDerivatives(pm, data, _pin_q(pm, q)).copy(),
    }


def _dense_norms(pm, n: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    arrays = [_pin_arrays(pm, rng.uniform(-np.pi, np.pi, n)) for _ in range(DENSE)]
    return {
        name: float(_norm_lower(np.array([a[name] for a in arrays])).max()) for name in arrays[0]
    }


@pytest.mark.parametrize("n, seed", [(3, 21), (4, 22)])
def test_certified_tensors_hold_against_pinocchio(tmp_path, n, seed):
    d, pm = random_chain(tmp_path, n, seed)
    model = model_of(d)
    dense = _dense_norms(pm, n, seed)
    tensors = trig_tensors(model)
    mats, scalars = matrix_objectives(model), objectives(model)
    for name in ("alpha_M", "c1", "c2", "c_g"):
        c = certify_matrix(
            mats[name], scalars[name], rtol=1e-2, budget=200_000, tensor=tensors[name]
        )
        assert c.method == METHOD and c.converged
        assert c.certified >= dense[name] * (1 + 1e-6)  # the differences' error is ~1e-10
        assert c.certified >= c.attained >= dense[name] * (1 - 0.02)
        assert c.gap <= 0.01 + c.method_gap + 1e-9  # rtol above the flattening at the point


def test_ur5_bounds_hold_against_pinocchio():
    """UR5 (a stopped search keeps a valid bound): certified ≥ Pinocchio at 1000 points."""
    from vatc.model.urdf import resolve_urdf
    from vatc.scenarios import load_scenario

    sc = load_scenario("ur5")
    model = model_of(sc.model)
    pm = pin.buildModelFromUrdf(str(resolve_urdf(sc.model.urdf)))
    assert pm.nv == model.n
    dense = _dense_norms(pm, model.n, 7)
    tensors = trig_tensors(model)
    for name, budget in (("c_g", 20_000), ("alpha_M", 1_000), ("c1", 1_000), ("c2", 200)):
        res = certify_tensor(tensors[name], rtol=1e-2, budget=budget)
        assert np.isfinite(res.upper) and res.upper >= dense[name]
        assert res.attained <= res.upper
