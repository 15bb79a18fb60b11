"""The ``verified PD`` method (λm{M}, λM{M} of URDF arms) against independent evaluation.

M as a trigonometric polynomial must reproduce the model's M; the expansion's remainder
bound must hold at random points of boxes; Rump's test must accept and reject what it
should; the certified bounds must hold against dense Pinocchio evaluation of random URDF
chains (the generator of ``test_urdf_bounds``) and converge there within the tolerance.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from vatc.model import ArmDescription, Link, ManipulatorModel, model_of
from vatc.verification import trig_polynomial as tp
from vatc.verification import verified_pd as vp
from vatc.verification.constants import (
    _Builder,
    certify_matrix,
    mass_polynomial,
    matrix_objectives,
    objectives,
)
from vatc.verification.matrix_bounds import unit_vector

pin = pytest.importorskip("pinocchio")

from tests.verification.test_urdf_bounds import _dense, _pin_m, random_chain  # noqa: E402


def test_relative_angle_arm_is_a_trig_polynomial_in_sums_of_angles_only():
    """cos(q1 + q2) is not sin/cos of one joint angle, but of a sum of angles: mass_polynomial
    takes the degree walk's sums there (and verified PD applies), never the bare angles."""
    links = (Link.uniform_rod(3.0, 0.5), Link.uniform_rod(2.0, 0.4), Link(0.7, 0.4, 0.3, 0.01))
    model = ManipulatorModel(ArmDescription(links=links, angles="relative", unknown=("m3",)))
    b = _Builder(model)
    q = ca.SX.sym("q", 3)
    with pytest.raises(ValueError, match="not a trigonometric polynomial"):
        tp.TrigMass(ca.reshape(b.M(q), 9, 1), q, b.p, b.p_value, 3)
    trig = mass_polynomial(model)
    assert trig is not None and trig.sums
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-np.pi, np.pi, 3)
        at = trig.at(x[trig.active][:, None])[0]
        assert np.allclose(at, model.M(x), atol=1e-10, rtol=0)


def test_degree_walk_counts_products_and_rejects_other_uses_of_q():
    q = ca.SX.sym("q", 2)
    p = ca.SX.sym("p")
    exprs = [ca.cos(q[0]) * ca.sin(q[0]) * p, ca.sin(q[1]) ** 2 + ca.cos(q[0]), q[0] * 1.0]
    f = ca.Function("f", [q, p], [ca.vertcat(*exprs)])
    deg = tp.trig_degrees(f, 0)
    assert deg[0].tolist() == [2, 0]
    assert deg[1].tolist() == [1, 2]
    assert deg[2, 0] >= tp._UNBOUNDED and deg[2, 1] == 0


def test_rump_test_accepts_and_rejects():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5))
    k = a @ a.T + 0.01 * np.eye(5)
    lmin = np.linalg.eigvalsh(k)[0]
    small = np.full((1, 5, 5), 0.2 * lmin / 5)  # ‖R‖₂ ≤ 0.2 λmin: stays PD
    assert vp.passes(k[None], small)[0]
    assert not vp.passes((k - 1.01 * lmin * np.eye(5))[None], np.zeros((1, 5, 5)))[0]
    big = np.full((1, 5, 5), 1.5 * lmin / 5)  # R = −e can take λmin below 0
    assert not vp.passes(k[None], big)[0]


@pytest.mark.parametrize("n, seed", [(3, 31), (4, 32)])
def test_expansion_reproduces_m_and_bounds_the_remainder(tmp_path, n, seed):
    d, _ = random_chain(tmp_path, n, seed)
    model = model_of(d)
    trig = mass_polynomial(model)
    assert trig is not None and 0 not in trig.active  # M never depends on the first joint
    rng = np.random.default_rng(seed)
    beta = np.array(list(itertools.product(range(3), repeat=trig.d)))
    worst = 0.0
    for r in (0.05, 0.4, np.pi / 4):
        for _ in range(40):
            c = rng.uniform(-np.pi, np.pi, (trig.d, 1))
            terms, e, _ = trig.expand(c - r, c + r)
            q0 = np.zeros(n)
            q0[trig.active] = c[:, 0]
            np.testing.assert_allclose(terms[0, 0], model.M(q0), atol=1e-12)  # A0 = M(c)
            np.testing.assert_allclose(trig.at(c)[0], model.M(q0), atol=1e-12)
            delta = rng.uniform(-r, r, trig.d)
            q = q0.copy()
            q[trig.active] += delta
            phi = np.stack([np.ones_like(delta), np.sin(delta), 1 - np.cos(delta)])
            mono = np.prod(phi[beta, np.arange(trig.d)], axis=1)  # Π_k φ_(β_k)(δ_k)
            approx = np.einsum("m,mij->ij", mono, terms[0])
            ratio = np.abs(model.M(q) - approx) / np.maximum(e[0], 1e-300)
            worst = max(worst, float(ratio.max()))
    assert worst <= 1.0


@pytest.mark.parametrize("n, seed", [(3, 21), (4, 22)])
def test_certified_eigenvalues_hold_against_pinocchio(tmp_path, n, seed):
    d, pm = random_chain(tmp_path, n, seed)
    model = model_of(d)
    dense = _dense(pm, n, seed)
    trig = mass_polynomial(model)
    mats, scalars = matrix_objectives(model), objectives(model)
    for name in ("lambda_m", "lambda_M"):
        c = certify_matrix(mats[name], scalars[name], rtol=0.02, budget=20_000, trig=trig)
        assert c.method == "verified PD"
        assert c.converged and c.gap <= 0.021  # the target: (1 ∓ rtol) × the attained
        if name == "lambda_m":
            assert 0 < c.certified <= dense[name].min() and c.certified <= c.attained
        else:
            assert c.certified >= dense[name].max() and c.certified >= c.attained
        # the attained value is vᵀM(q)v at the reported point, by Pinocchio
        x = np.array(c.where["x"])
        v = np.array(ca.DM(unit_vector(ca.DM(x[n:]), n))).ravel()
        np.testing.assert_allclose(v @ _pin_m(pm, x[:n]) @ v, c.attained, rtol=1e-8)


def test_stopped_search_keeps_a_valid_bound(tmp_path):
    d, pm = random_chain(tmp_path, 4, 22)
    trig = mass_polynomial(model_of(d))
    assert trig is not None
    dense = _dense(pm, 4, 22)
    res = vp.certify_eigenvalue(trig, "lower", rtol=1e-4, budget=40)
    assert not res.converged and res.certified <= dense["lambda_m"].min()
    res = vp.certify_eigenvalue(trig, "upper", rtol=1e-4, budget=40)
    assert not res.converged and res.certified >= dense["lambda_M"].max()
    # stopped with boxes never expanded still queued (depth first): they keep the bound valid
    # for every q (finite, so that nothing downstream meets ±∞), never a claim past it
    for side, name in (("lower", "lambda_m"), ("upper", "lambda_M")):
        res = vp.certify_eigenvalue(trig, side, rtol=0.5, budget=16, batch=8)
        assert not res.converged and np.isfinite(res.certified)
        assert res.certified == pytest.approx(
            (1 if side == "lower" else -1) * vp._global_floor(trig, 1 if side == "lower" else -1)
        )
        if side == "lower":
            assert res.certified <= dense[name].min()
        else:
            assert res.certified >= dense[name].max()


def test_arc_triangle_holds_the_arc():
    """(sin δ, 1 − cos δ), |δ| ≤ r, has barycentric coordinates ≥ 0 in the triangle's corners."""
    rng = np.random.default_rng(5)
    r = np.array([[1e-6, 0.01, 0.3, 0.78, 1.2, 1.5]])
    arcs, s, u = tp._arc_triangle(r)
    for k in range(r.shape[1]):
        corners = arcs[k, 0, :, 1:]  # (3, 2): (s, u) of each corner
        delta = np.concatenate([rng.uniform(-r[0, k], r[0, k], 500), [-r[0, k], r[0, k], 0.0]])
        pts = np.stack([np.sin(delta), 2 * np.sin(0.5 * delta) ** 2], 1)  # 1 − cos δ, exactly
        lhs = np.vstack([corners.T, np.ones(3)])
        bary = np.linalg.solve(lhs, np.vstack([pts.T, np.ones(pts.shape[0])]))
        assert bary.min() >= -1e-12
        assert s[0, k] >= np.sin(r[0, k]) and u[0, k] >= 2 * np.sin(0.5 * r[0, k]) ** 2


@pytest.mark.parametrize("n, seed", [(3, 41), (4, 42)])
def test_corners_bound_lambda_min_on_the_box(tmp_path, n, seed):
    """λmin(M(q)) on a box ≥ the least λmin at the triangles' corners − ‖e‖₂ (steps 2–3)."""
    d, _ = random_chain(tmp_path, n, seed)
    model = model_of(d)
    trig = mass_polynomial(model)
    assert trig is not None
    rng = np.random.default_rng(seed)
    for r in (0.1, 0.5):
        c = rng.uniform(-np.pi, np.pi, (trig.d, 8))
        terms, e, arcs = trig.expand(c - r, c + r)
        verts, round_v = tp.vertex_matrices(terms, arcs)
        floor = np.linalg.eigvalsh(verts)[:, :, 0].min(axis=1)
        floor -= np.linalg.norm(e + round_v, 2, axis=(1, 2))
        top = np.linalg.eigvalsh(verts)[:, :, -1].max(axis=1)
        top += np.linalg.norm(e + round_v, 2, axis=(1, 2))
        for b in range(c.shape[1]):
            q = np.zeros((300, n))
            q[:, trig.active] = c[:, b] + rng.uniform(-r, r, (300, trig.d))
            lam = np.array([np.linalg.eigvalsh(model.M(x))[[0, -1]] for x in q])
            assert lam[:, 0].min() >= floor[b] - 1e-12
            assert lam[:, 1].max() <= top[b] + 1e-12


@pytest.mark.parametrize("n, seed, side", [(3, 51, "lower"), (4, 52, "lower"), (4, 53, "upper")])
def test_box_test_never_passes_a_box_that_reaches_below_the_target(tmp_path, n, seed, side):
    """Every stage (whole box, corners by Gershgorin, Rump) against dense Pinocchio sampling.

    At λ just past the box's sampled extreme eigenvalue no box may pass; at λ with a margin
    of 30 % of the centre's gap most pass, and the two cheap stages pass some of them (the
    test would be vacuous otherwise).
    """
    d, pm = random_chain(tmp_path, n, seed)
    trig = mass_polynomial(model_of(d))
    assert trig is not None
    sign = 1.0 if side == "lower" else -1.0
    rng = np.random.default_rng(seed)
    passed = np.zeros(4, dtype=np.int64)
    for r in (0.02, 0.1, 0.3, 0.6):
        c = rng.uniform(-np.pi, np.pi, (trig.d, 12))
        terms, e, arcs = trig.expand(c - r, c + r)
        for b in range(c.shape[1]):
            q = np.zeros((400, n))
            q[:, trig.active] = c[:, b] + rng.uniform(-r, r, (400, trig.d))
            q[:2, trig.active] = c[:, b] - r, c[:, b] + r  # two corners of the q-box
            lam = np.array([np.linalg.eigvalsh(_pin_m(pm, x))[[0, -1]] for x in q])
            extreme = sign * (lam[:, 0].min() if side == "lower" else lam[:, 1].max())
            one = (terms[b : b + 1], e[b : b + 1], arcs[b : b + 1])
            above = extreme + 1e-9 * abs(extreme)  # σλ past the sampled extreme: must fail
            good, verts, err, dims = vp.box_test(*one, sign, above)
            assert not good[0] and verts.shape[0] == 1 and dims.shape == (1,)
            centre = sign * np.linalg.eigvalsh(sign * terms[b, 0])[0]
            below = extreme - 0.3 * abs(centre - extreme) - 1e-3 * abs(extreme)
            vp.box_test(*one, sign, below, count=passed)
    assert passed[0] > 0 and passed[1] > 0  # the whole-box and Gershgorin stages do work
    assert passed[:3].sum() >= 30  # of 48 boxes with a margin


def test_verified_pd_certifies_at_its_own_rtol_floor(tmp_path):
    """A finer --rtol is raised to PD_RTOL_FLOOR for λm, λM; the constant says so."""
    from vatc.verification.constant_table import PD_RTOL_FLOOR

    d, pm = random_chain(tmp_path, 3, 21)
    model = model_of(d)
    dense = _dense(pm, 3, 21)
    trig = mass_polynomial(model)
    mats, scalars = matrix_objectives(model), objectives(model)
    c = certify_matrix(mats["lambda_m"], scalars["lambda_m"], rtol=1e-3, trig=trig)
    assert c.rtol == PD_RTOL_FLOOR == vp.pd_rtol(1e-3) and vp.pd_rtol(0.05) == 0.05
    assert c.converged and 0.5 * PD_RTOL_FLOOR <= c.gap <= 1.05 * PD_RTOL_FLOOR
    assert 0 < c.certified <= dense["lambda_m"].min()
    assert c.to_json()["rtol"] == PD_RTOL_FLOOR


def test_verify_help_names_the_floor():
    from click.testing import CliRunner

    from vatc.cli import main
    from vatc.verification.constant_table import PD_RTOL_FLOOR

    result = CliRunner().invoke(main, ["verify", "--help"], terminal_width=200)
    assert result.exit_code == 0
    assert f"(method verified PD) use at least {PD_RTOL_FLOOR:g}" in " ".join(result.stdout.split())


def test_report_shows_the_tolerance_each_constant_was_certified_at():
    import types

    from vatc.verification import report
    from vatc.verification.constant_table import CONSTANT_SPECS
    from vatc.verification.constants import Constant, Constants

    found = {
        s.name: Constant(s.name, s.symbol, 1.0, 1.0, rtol=0.02 if "lambda" in s.name else 0.01)
        for s in CONSTANT_SPECS
    }
    constants = Constants(**found, rtol=0.01)
    result = types.SimpleNamespace(
        constants=constants, scenario=types.SimpleNamespace(model=types.SimpleNamespace(n=6))
    )
    text = report._constants_section(result, False)[-1].text
    assert "relative tolerance 0.01 (λm{M}: 0.02, λM{M}: 0.02), budget" in text
    found["lambda_m"].rtol = found["lambda_M"].rtol = 0.01
    assert "relative tolerance 0.01, budget" in report._constants_section(result, False)[-1].text


def test_gershgorin_lower_bound_closed_form_and_sign():
    """Diagonal Y: the bound is 1 + min Y_ii − the largest row sum of N (less a few ulp);
    its sign decides _gershgorin, and > 0 implies λmin(I + Y + Z) > 0 for sampled |Z| ≤ N."""
    y = np.diag([0.5, -0.2, 0.1])[None]
    noise = np.full((1, 3, 3), 0.01)
    lower = vp._gershgorin_lower(y, noise)[0]
    assert lower == pytest.approx(1 - 0.2 - 0.03, abs=1e-14) and lower < 1 - 0.2 - 0.03
    rng = np.random.default_rng(9)
    y = rng.normal(scale=0.3, size=(400, 4, 4))
    y = 0.5 * (y + np.swapaxes(y, 1, 2))
    noise = np.abs(rng.normal(scale=0.02, size=(400, 4, 4)))
    lower = vp._gershgorin_lower(y, noise)
    assert np.array_equal(lower > 0, vp._gershgorin(y, noise))
    assert 0 < (lower > 0).sum() < 400
    for _ in range(20):
        z = noise * rng.uniform(-1, 1, noise.shape)
        z = 0.5 * (z + np.swapaxes(z, 1, 2))  # symmetric, |Z| ≤ N still
        lam = np.linalg.eigvalsh(np.eye(4) + y + z)[:, 0]
        assert np.all(lam[lower > 0] > 0)


def test_rump_verdicts_do_not_depend_on_the_corners_order(tmp_path, monkeypatch):
    """A box passes Rump's stage iff all its corners pass, whichever corner is tried first.

    With the Gershgorin bound replaced by a random ranking (always < 0: every corner goes to
    Rump), box_test's verdicts must be the same for every ranking: the weakest-first order
    may only skip corners of boxes that have already failed.
    """
    d, _ = random_chain(tmp_path, 4, 52)
    trig = mass_polynomial(model_of(d))
    assert trig is not None
    rng = np.random.default_rng(4)
    c = rng.uniform(-np.pi, np.pi, (trig.d, 40))
    terms, e, arcs = trig.expand(c - 0.05, c + 0.05)
    centre = np.linalg.eigvalsh(terms[:, 0])[:, 0]
    target = float(np.median(centre)) * 0.98  # about half the boxes can pass
    verdicts = []
    for seed in range(3):
        order = np.random.default_rng(seed)

        def ranking(y: np.ndarray, noise: np.ndarray, order=order) -> np.ndarray:
            return -1.0 - order.uniform(size=y.shape[:-2])

        monkeypatch.setattr(vp, "_gershgorin_lower", ranking)
        count = np.zeros(4, dtype=np.int64)
        good = vp.box_test(terms, e, arcs, 1.0, target, count=count)[0]
        assert count[0] == count[1] == 0  # Rump alone decided
        verdicts.append(good)
    assert 5 <= verdicts[0].sum() <= 35
    assert all(np.array_equal(v, verdicts[0]) for v in verdicts)
    monkeypatch.undo()
    real = vp.box_test(terms, e, arcs, 1.0, target)[0]
    assert np.all(real >= verdicts[0])  # the Gershgorin stages only add passes
