"""The certified sampling period h* (verification/sampled_certified.py), checked by hand and
against the real co-simulation at h*."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.model import model_of
from vatc.scenarios import load_scenario
from vatc.verification.sampled_certified import (
    EPSILONS,
    H_CAP,
    certify_sampling,
    family_h_star,
    lambda_integral,
)


def _lams(result):
    return result.conditions["lambda1"].lhs, result.conditions["lambda2"].lhs


@pytest.fixture(scope="module")
def cert(suggested_result):
    sc = suggested_result.scenario
    return certify_sampling(
        sc, model_of(sc.model), suggested_result.constants, *_lams(suggested_result)
    )


def test_paper_gains_get_no_h_star(paper_result):
    sc = paper_result.scenario
    c = certify_sampling(sc, model_of(sc.model), paper_result.constants, *_lams(paper_result))
    assert c.status == "undecided" and c.h_star is None and "λ1 > 0" in c.note
    assert c.to_json()["label"] == "undecided"


def test_h_star_of_paper_suggested_is_far_below_the_fmu_step(cert):
    assert cert.status == "certified" and cert.to_json()["label"] == "certified"
    assert 1e-7 < cert.h_star < 2e-7  # 0.135 µs: thousands of times below the 0.5 ms step
    assert not cert.covers_step and cert.radius(cert.step) is None


def test_figures_by_hand(cert, suggested_result):
    """Recompute h* from the printed figures (docs/verification.md, worked example)."""
    k, lv, sups = cert.inputs, cert.level, cert.sups
    consts = suggested_result.constants
    kp, kv, a = k["kp"], k["kv"], k["alpha"]
    assert math.isclose(k["pd16"], kp + a * kv - a * a * consts.lambda_M.certified, rel_tol=1e-12)
    assert math.isclose(cert.sigma, math.sqrt(1 / cert.lam1 + a * a / cert.lam2), rel_tol=1e-12)
    c = cert.c0 * (1 + lv.epsilon)
    e_bar = math.sqrt(2 * c / k["pd16"])
    th_bar = math.sqrt(2 * c * 2.0)
    v_bar = 15.0 + consts.dqd.upper
    tau = sups.tau_d + sups.phi_d * th_bar + kp * e_bar + kv * v_bar
    ddq = (tau + consts.c1.upper * 15.0**2 + sups.g_bar) / consts.lambda_m.certified
    s_bar = v_bar + a * (e_bar + H_CAP * v_bar)
    dth = 20.0 * (th_bar + 3.0) + 2.0 * sups.phi_d * s_bar
    dtau = sups.dtau_d + sups.dphi_d * th_bar + sups.phi_d * dth + kp * v_bar
    dtau += kv * (ddq + consts.ddqd.upper)
    quad = 0.5 * (cert.sigma * dtau) ** 2 + 0.5 * a * th_bar * sups.phi_d * ddq
    lin = th_bar * sups.phi_d * ddq
    for got, want in [(lv.e_bar, e_bar), (lv.dtau_bar, dtau), (lv.quad, quad), (lv.lin, lin)]:
        assert math.isclose(got, want, rel_tol=1e-9)
    rhs = cert.c0 * lv.epsilon / 10.0
    h = (-lin + math.sqrt(lin * lin + 4 * quad * rhs)) / (2 * quad)
    assert math.isclose(cert.h_star, h, rel_tol=1e-6) and cert.h_star <= h
    assert lv.r(cert.h_star) * 10.0 <= cert.c0 * lv.epsilon * (1 + 1e-9)
    assert lv.epsilon in EPSILONS


def test_c0_from_v0_and_the_lambda_integral(cert, suggested_result):
    sc = suggested_result.scenario
    exact = 20.0 * (1 - math.exp(-10.0))
    assert exact <= lambda_integral(sc) <= exact * 1.01
    # V(0) is that of the reference run, d = θ̂(0) − θ = −3, Γ = 2: ½·9/2·∫λ
    assert math.isclose(cert.v0, suggested_result.invariance.v0, rel_tol=1e-9)
    assert math.isclose(cert.c0, cert.v0 + 2.25 * cert.lambda_integral, rel_tol=1e-12)


def test_no_gains_of_the_family_reach_one_ms(suggested_result, cert):
    sc = suggested_result.scenario
    best = family_h_star(sc, model_of(sc.model), suggested_result.constants, cert.sups)
    assert cert.h_star <= best.h_star < 1e-5  # the family's best is µs, not ms
    assert best.grid > 1000


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from vatc.fmu_build import build_fmus

    return build_fmus(load_scenario("paper-suggested"), tmp_path_factory.mktemp("fmus"))


def test_cosim_at_h_star_stays_within_the_stated_bounds(cert, fmus):
    """At h ≤ h* the co-simulation's V(t) stays below c0 + r(h)t and the running mean of
    ‖(q̃, q̃̇)‖² below (2c0/t + 2r(h))/min(λ1, λ2), over 3000 steps (0.4 ms of the run)."""
    from vatc.cosim.master import Master

    h = float(f"{cert.h_star:.2g}")
    h = h if h <= cert.h_star else cert.h_star * 0.9
    sc = load_scenario("paper-suggested")
    steps = 3000
    sc = sc.replace(horizon=steps * h, step=h)
    with Master(sc, fmus.controller, fmus.plant, step=h) as master:
        run = master.run(progress=False)
    assert run.diverged_at is None and run.V.size == steps + 1
    t = np.arange(run.V.size) * h
    r = cert.level.r(h)
    assert np.all(run.V <= cert.c0 + r * t)
    z2 = np.sum(run.e**2, axis=1) + np.sum((run.dq - run.dq_ref) ** 2, axis=1)
    mean = np.cumsum(0.5 * (z2[1:] + z2[:-1]) * h) / t[1:]
    assert np.all(mean <= (2 * cert.c0 / t[1:] + 2 * r) / min(cert.lam1, cert.lam2))
    assert cert.radius(h) is not None and cert.radius(h) > 0
    assert np.max(run.dq_norm) <= sc.gamma_bar  # A2 along the run
