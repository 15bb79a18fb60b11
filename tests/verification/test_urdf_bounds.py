"""Certified constants of URDF arms against dense independent evaluation (Pinocchio).

Randomly generated serial chains with what real URDFs have: joint axes not aligned with any
frame axis, joint origins with rotations, inertials offset and rotated in their link, a
fixed side link and a locked revolute side link (both lumped into their parent body).
Pinocchio reads the same file (the locked joint by ``buildReducedModel``); the model's M
must be Pinocchio's CRBA, and the certified bounds (the q-box method, small budgets: valid
but not tight) must hold against a dense sample of Pinocchio's M and ∂g/∂q, while the
attained value must be one Pinocchio reproduces at the reported point.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vatc.model import model_of
from vatc.model.spatial import SpatialArmDescription
from vatc.verification.constants import certify_matrix, matrix_objectives, objectives
from vatc.verification.matrix_bounds import unit_vector

pin = pytest.importorskip("pinocchio")

SAMPLES = 3000
BUDGET = 1500  # boxes per constant: loose bounds, still bounds


def _vec(v) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _link(name: str, rng: np.random.Generator) -> str:
    """A link whose inertial is offset and rotated, with a random positive-definite inertia."""
    a = rng.normal(size=(3, 3))
    inertia = a @ a.T * 0.01 + np.eye(3) * 0.002
    mass = rng.uniform(0.3, 3.0)
    xx, xy, xz, yy, yz, zz = (
        inertia[i, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    )
    return (
        f'<link name="{name}"><inertial><origin xyz="{_vec(rng.uniform(-0.1, 0.1, 3))}" '
        f'rpy="{_vec(rng.uniform(-np.pi, np.pi, 3))}"/><mass value="{mass:.6f}"/>'
        f'<inertia ixx="{xx:.8f}" ixy="{xy:.8f}" ixz="{xz:.8f}" iyy="{yy:.8f}" '
        f'iyz="{yz:.8f}" izz="{zz:.8f}"/></inertial></link>'
    )


def _joint(name: str, kind: str, parent: str, child: str, rng: np.random.Generator) -> str:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_vec(rng.uniform(-0.3, 0.3, 3))}" rpy="{_vec(rng.uniform(-1, 1, 3))}"/>'
        f'<axis xyz="{_vec(axis)}"/><limit lower="-3" upper="3" effort="1" velocity="1"/>'
        "</joint>"
    )


def random_chain(tmp_path, n: int, seed: int) -> tuple[SpatialArmDescription, object]:
    """n revolute joints with unaligned axes; a fixed and a locked side link on link 1."""
    rng = np.random.default_rng(seed)
    links = ["base"] + [f"l{k}" for k in range(1, n + 1)] + ["side_fixed", "side_locked"]
    body = "".join(_link(name, rng) for name in links)
    chain = [_joint(f"j{k}", "revolute", links[k - 1], links[k], rng) for k in range(1, n + 1)]
    chain.append(_joint("fixed_side", "fixed", "l1", "side_fixed", rng))
    chain.append(_joint("locked_side", "revolute", "l1", "side_locked", rng))
    path = tmp_path / f"chain{seed}.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="c{seed}">{body}{"".join(chain)}</robot>')
    locked = {"locked_side": 0.4}
    d = SpatialArmDescription.from_mapping(
        {
            "urdf": str(path),
            "base_link": "base",
            "tip_link": f"l{n}",
            "unknown": [f"m{n}"],
            "locked": locked,
        }
    )
    full = pin.buildModelFromUrdf(str(path))
    q_ref = pin.neutral(full)
    q_ref[full.joints[full.getJointId("locked_side")].idx_q] = locked["locked_side"]
    reduced = pin.buildReducedModel(full, [full.getJointId("locked_side")], q_ref)
    return d, reduced


def _dense(pm, n: int, seed: int) -> dict[str, np.ndarray]:
    """Eigenvalues of M(q) and ‖∂g/∂q‖₂ at SAMPLES random configurations (Pinocchio)."""
    rng = np.random.default_rng(seed)
    data = pm.createData()
    lmin, lmax, cg = [], [], []
    for _ in range(SAMPLES):
        q = rng.uniform(-np.pi, np.pi, n)
        m = pin.crba(pm, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        w = np.linalg.eigvalsh(m)
        lmin.append(w[0])
        lmax.append(w[-1])
        dg = pin.computeGeneralizedGravityDerivatives(pm, data, q)
        cg.append(np.linalg.norm(dg, 2))
    return {"lambda_m": np.array(lmin), "lambda_M": np.array(lmax), "c_g": np.array(cg)}


def _pin_m(pm, q: np.ndarray) -> np.ndarray:
    m = pin.crba(pm, pm.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


@pytest.mark.parametrize("n, seed", [(3, 21), (4, 22)])
def test_random_chain_bounds_hold_against_pinocchio(tmp_path, n, seed):
    d, pm = random_chain(tmp_path, n, seed)
    model = model_of(d)
    assert pm.nq == n == model.n
    rng = np.random.default_rng(seed + 100)
    for _ in range(20):  # the model is Pinocchio's (both read the same file)
        q = rng.uniform(-np.pi, np.pi, n)
        np.testing.assert_allclose(model.M(q), _pin_m(pm, q), atol=1e-10)
    dense = _dense(pm, n, seed)
    mats, scalars = matrix_objectives(model), objectives(model)
    for name in ("lambda_m", "lambda_M", "c_g"):
        c = certify_matrix(mats[name], scalars[name], rtol=1e-2, budget=BUDGET)
        if name == "lambda_m":
            assert c.certified <= dense[name].min() and c.certified <= c.attained
        else:
            assert c.certified >= dense[name].max() and c.certified >= c.attained
        if name != "c_g":  # the attained value is vᵀM(q)v at the reported point
            x = np.array(c.where["x"])
            v = np.array(ca.DM(unit_vector(ca.DM(x[n:]), n))).ravel()
            np.testing.assert_allclose(v @ _pin_m(pm, x[:n]) @ v, c.attained, rtol=1e-8)
