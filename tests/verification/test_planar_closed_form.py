"""Closed forms of planar arms with absolute angles (planar_closed_form.py).

Each closed form is checked three independent ways: against the other methods' certified
enclosures (the exact search on the paper arm, the q-box method on three links), against a
dense numpy evaluation of the definitions, and by the value the model's own expression
takes at the closed form's witness (configuration and unit vectors).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from vatc.control import Trajectory
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.verification import planar_closed_form as pcf
from vatc.verification.constant_table import TRAJECTORY_NAMES
from vatc.verification.constants import (
    certify_matrix,
    certify_planar,
    compute_constants,
    matrix_objectives,
    objectives,
)

NAMES = ("lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g")


def _arm(n: int, angles: str = "absolute", gravity_angle: float = 0.0) -> ManipulatorModel:
    """n links of falling mass and length; the last with its own lc and inertia."""
    links = [Link.uniform_rod(6.0 - k, 0.6 - 0.05 * k) for k in range(n - 1)]
    links.append(Link(0.7, 0.4, 0.3, 0.01))
    description = ArmDescription(
        links=tuple(links),
        angles=angles,
        gravity=9.81,
        gravity_angle=gravity_angle,
        unknown=(f"m{n}",),
    )
    return ManipulatorModel(description)


def _planar(model: ManipulatorModel, rtol: float = 1e-3) -> dict:
    structure = pcf.planar_structure(model)
    assert structure is not None
    scalars = objectives(model)
    return {k: certify_planar(structure, scalars[k], rtol=rtol, budget=200_000) for k in NAMES}


def test_structure_needs_absolute_angles():
    assert pcf.planar_structure(_arm(3, "relative")) is None
    s = pcf.planar_structure(_arm(3))
    assert s is not None and s.n == 3
    np.testing.assert_allclose(s.h, _arm(3).M(np.zeros(3)), rtol=0, atol=1e-15)
    assert np.all(s.h_radius < 1e-14)


def test_structure_check_rejects_a_relative_angle_model():
    """structure_holds is a real check: the relative-angle M is no H∘cos(q_i − q_j)."""
    import casadi as ca

    model = _arm(3, "relative")
    q = ca.SX.sym("q", 3)
    p = ca.SX.sym("p", model.n_theta + model.theta0.size)
    theta, theta0 = p[: model.n_theta], p[model.n_theta :]
    m_fn = ca.Function("m", [q, p], [ca.vec(model.mass_matrix(q, theta, theta0))])
    dg = ca.jacobian(model.gravity(q, theta, theta0), q)
    dg_fn = ca.Function("dg", [q, p], [ca.vec(dg)])
    p_value = np.concatenate([model.theta, model.theta0])
    h = np.array(model.M(np.zeros(3)))
    gamma = np.diag(np.array(dg_fn(np.zeros(3), p_value)).reshape(3, 3))
    assert not pcf.structure_holds(m_fn, dg_fn, p_value, h, gamma, 0.0)
    absolute = _arm(3)
    m_fn = ca.Function("m", [q, p], [ca.vec(absolute.mass_matrix(q, theta, theta0))])
    dg_fn = ca.Function("dg", [q, p], [ca.vec(ca.jacobian(absolute.gravity(q, theta, theta0), q))])
    s = pcf.planar_structure(absolute)
    assert pcf.structure_holds(m_fn, dg_fn, p_value, s.h, s.gamma, 0.0)


def test_paper_arm_closed_forms_inside_the_exact_search():
    """The paper arm (exact search, the paper's closed forms) and the planar closed forms."""
    model = ManipulatorModel(paper_arm())
    exact = compute_constants(model, Trajectory.sine_cosine(1.0, 2 * math.pi), 10.0)
    planar = _planar(model)
    for name in NAMES:
        e, p = getattr(exact, name), planar[name]
        assert e.method == "exact" and p.method.startswith("closed form")
        lo, hi = e.lower, e.upper  # the exact search's enclosure of the true value
        assert lo * (1 - 1e-12) <= p.attained and p.certified <= hi * (1 + 1e-3), name
        assert p.lower <= p.upper
    # the paper's own closed forms (errata in docs/errata.md)
    assert planar["lambda_m"].certified == pytest.approx((21 - math.sqrt(401)) / 2, rel=1e-12)
    assert planar["alpha_M"].certified == pytest.approx(10 * math.sqrt(2), rel=1e-3)
    assert planar["c1"].certified == pytest.approx(10.0, rel=1e-12)
    assert planar["c2"].certified == pytest.approx(10 * math.sqrt(2), rel=1e-12)
    assert planar["c_g"].certified == pytest.approx(11 * 9.81, rel=1e-12)


def test_three_links_closed_forms_inside_the_q_box_enclosures():
    model = _arm(3)
    planar = _planar(model)
    scalars = objectives(model)
    for name, matrix in matrix_objectives(model).items():
        q_box = certify_matrix(matrix, scalars[name], rtol=1e-2, budget=20_000)
        p = planar[name]
        assert q_box.lower * (1 - 1e-12) <= p.attained, name
        assert p.certified <= q_box.upper * (1 + 1e-12), name


@pytest.mark.parametrize(("n", "gravity_angle"), [(4, 0.0), (5, math.pi), (6, 0.3)])
def test_closed_forms_bound_dense_evaluation_and_are_reached(n, gravity_angle):
    model = _arm(n, gravity_angle=gravity_angle)
    planar = _planar(model, rtol=1e-2 if n < 6 else 3e-2)
    for name in NAMES:
        c = planar[name]
        assert c.converged
        assert c.lower <= c.upper
        # the value of the model's expression at the witness: the closed form is reached
        tol = 3e-2 if name == "alpha_M" else 1e-10
        assert c.gap <= tol, (name, c.certified, c.attained)
    rng = np.random.default_rng(n)
    qs = rng.uniform(-math.pi, math.pi, (1500, n))
    units = rng.standard_normal((1500, 2, n))
    units /= np.linalg.norm(units, axis=2, keepdims=True)
    h = 1e-6
    worst = dict.fromkeys(NAMES, 0.0)
    worst["lambda_m"] = math.inf
    for q, (y, u) in zip(qs, units, strict=True):
        eig = np.linalg.eigvalsh(model.M(q))
        worst["lambda_m"] = min(worst["lambda_m"], eig[0])
        worst["lambda_M"] = max(worst["lambda_M"], eig[-1])
        d_m = (model.M(q + h * u) - model.M(q - h * u)) / (2 * h)  # ∂M/∂q·u
        worst["alpha_M"] = max(worst["alpha_M"], np.linalg.norm(d_m, 2))
        worst["c1"] = max(worst["c1"], np.linalg.norm(model.C(q, y), 2))
        d_c = (model.C(q + h * u, y) - model.C(q - h * u, y)) / (2 * h)
        worst["c2"] = max(worst["c2"], np.linalg.norm(d_c, 2))
        d_g = (model.g(q + h * u) - model.g(q - h * u)) / (2 * h)
        worst["c_g"] = max(worst["c_g"], np.linalg.norm(d_g))
    assert planar["lambda_m"].certified <= worst["lambda_m"]
    for name in NAMES[1:]:
        assert worst[name] <= planar[name].certified * (1 + 1e-8), name


def test_alpha_m_search_against_an_independent_ascent():
    """αM's branch and bound lies above 40 random ascents of σmax([D_z, H])."""
    model = _arm(5)
    s = pcf.planar_structure(model)
    c = pcf.alpha_m_bound(s, rtol=1e-3, budget=200_000)
    rng = np.random.default_rng(1)
    best = 0.0
    for _ in range(40):
        z = pcf._polish_z(s.h, rng.standard_normal(5), sweeps=200)
        best = max(best, np.linalg.norm((z[:, None] - z[None, :]) * s.h, 2))
    assert best <= c.certified <= best * (1 + 1e-3)
    assert c.converged and c.method == "closed form, z-search"


def test_helmert_basis_is_orthonormal_and_orthogonal_to_ones():
    for n in (2, 3, 6):
        b = pcf.helmert_basis(n)
        np.testing.assert_allclose(b.T @ b, np.eye(n - 1), atol=1e-15)
        np.testing.assert_allclose(b.T @ np.ones(n), 0.0, atol=1e-15)


def test_six_links_every_constant_converged_by_compute_constants():
    model = _arm(6)
    c = compute_constants(model, Trajectory.sine_cosine(0.5, 1.0), 10.0, rtol=3e-2)
    for name in NAMES:
        constant = getattr(c, name)
        assert constant.converged and constant.gap <= 3e-2, name
        assert constant.method.startswith("closed form")
    for name in TRAJECTORY_NAMES:  # the 1-D sups stay at the default 1e-3 however coarse
        constant = getattr(c, name)
        assert constant.rtol == 1e-3 and constant.converged and constant.gap <= 1e-3, name


def test_cone_bound_holds_at_random_unit_vectors_of_random_cones():
    """SphereCaps: the bound of a box ≥ σmax(A(z)) at every unit z of its cone (sampled)."""
    s = pcf.planar_structure(_arm(5))
    caps = pcf.SphereCaps(s.h, pcf.helmert_basis(5))
    rng = np.random.default_rng(2)
    m = caps.m
    for _ in range(200):
        face = int(rng.integers(m))
        width = 10.0 ** rng.uniform(-3, 0.3)
        centre = rng.uniform(-1, 1, m - 1)
        lo = np.clip(centre - width / 2, -1, 1)
        hi = np.clip(centre + width / 2, -1, 1)
        lo_x, hi_x = np.concatenate([[face], lo])[:, None], np.concatenate([[face], hi])[:, None]
        upper, proven, target, _ = caps(lo_x, hi_x)
        assert proven[0] <= target[0] <= upper[0]
        u = rng.uniform(lo, hi, (300, m - 1))
        w = np.insert(u, face, 1.0, axis=1)
        z = (w / np.linalg.norm(w, axis=1, keepdims=True)) @ caps.basis.T
        values = [np.linalg.norm((zk[:, None] - zk[None, :]) * s.h, 2) for zk in z]
        assert max(values) <= upper[0]


def test_default_rtol_is_tight_where_the_closed_forms_apply():
    from vatc.verification import default_rtol

    assert default_rtol(paper_arm()) == 1e-3
    assert default_rtol(_arm(4).description) == 1e-3
    assert default_rtol(_arm(4, "relative").description) == 1e-2


def _random_structure(n: int, seed: int) -> pcf.PlanarStructure:
    g = np.random.default_rng(seed).standard_normal((n, n))
    h = g @ g.T + n * np.eye(n)
    return pcf.PlanarStructure(h, np.zeros((n, n)), np.ones(n), np.zeros(n), 0.0)


def _best_ascent(h: np.ndarray, starts: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    best = 0.0
    for _ in range(starts):
        z = pcf._polish_z(h, rng.standard_normal(h.shape[0]), sweeps=200)
        best = max(best, float(np.linalg.norm((z[:, None] - z[None, :]) * h, 2)))
    return best


@pytest.mark.parametrize("n", [4, 7, 10])
def test_alpha_m_frobenius_bound_is_tight_on_chains(n):
    """λmax(L)^½ lies above 30 ascents of σmax([D_z, H]) and within 1e-5 of the best."""
    rods = tuple(Link.uniform_rod(6.0 - 0.55 * k, 0.5 - 0.03 * k) for k in range(n))
    model = ManipulatorModel(ArmDescription(links=rods, gravity=9.81, unknown=(f"m{n}",)))
    s = pcf.planar_structure(model)
    bound, _ = pcf.alpha_m_frobenius(s)
    best = _best_ascent(s.h, 30, n)
    assert best <= bound <= best * (1 + 1e-5)
    c = pcf.alpha_m_bound(s, rtol=1e-3, budget=1000)
    assert c.certified == bound and c.boxes == 0 and c.converged


@pytest.mark.parametrize("n", [5, 6])
def test_alpha_m_cone_search_where_the_frobenius_bound_is_loose(n):
    """A random H (A not of rank two at the maximiser): the cone search runs and is tight."""
    s = _random_structure(n, 3 + n)
    bound, _ = pcf.alpha_m_frobenius(s)
    best = _best_ascent(s.h, 40, n)
    assert bound > best * (1 + 1e-3)  # the closed form alone is not enough here
    c = pcf.alpha_m_bound(s, rtol=1e-3, budget=200_000)
    assert c.boxes > 0 and c.converged
    assert best <= c.certified <= best * (1 + 1e-3)


def test_cone_search_bound_never_rises():
    """The bound printed after each sweep of the cone search does not increase (it did:
    a child's tangent plane can give a larger bound than its parent's)."""
    from vatc.verification.branch_bound import search

    s = _random_structure(6, 9)
    caps = pcf.SphereCaps(s.h, pcf.helmert_basis(6))
    bounds: list[float] = []

    def progress(line: str) -> None:
        bounds.append(float(line.split("bound ")[1].split(",")[0]))

    res = search(caps, caps, rtol=1e-4, budget=20_000, batch=64, progress=progress)
    assert len(bounds) > 10
    assert all(b <= a for a, b in zip(bounds, bounds[1:], strict=False))
    assert res.upper <= bounds[0]


@pytest.mark.parametrize("n, gravity_angle", [(3, 0.0), (5, 0.7)])
def test_relative_angle_cg_is_the_norm_at_its_witness_and_above_every_sample(n, gravity_angle):
    """cg = λmax(Lᵀ|Γ|L) for relative angles: reached at its witness (the scalar objective
    in interval arithmetic there, an independent evaluation), never exceeded at 4 000
    random configurations (∂g/∂q of the model's own CasADi expression)."""
    model = _arm(n, "relative", gravity_angle)
    assert pcf.relative_gravity(_arm(n)) is None  # absolute angles: the other closed form
    g = pcf.relative_gravity(model)
    assert g is not None
    form = pcf.relative_c_g_bound(g)
    c = certify_planar(g, objectives(model)["c_g"])
    assert c.method == "closed form" and c.certified == form.certified
    assert c.attained <= c.certified <= c.attained * (1 + 1e-10)
    q = ca.SX.sym("q", n)
    jac = ca.jacobian(model.gravity(q, model.theta, model.theta0), q)
    dg = ca.Function("dg", [q], [jac]).map(4000)
    rng = np.random.default_rng(3)
    values = np.array(dg(rng.uniform(-math.pi, math.pi, (n, 4000))), dtype=float)
    norms = [np.linalg.norm(values[:, k * n : (k + 1) * n], 2) for k in range(4000)]
    assert max(norms) <= form.certified
    assert max(norms) >= 0.9 * form.certified  # the samples come near: not a loose bound
