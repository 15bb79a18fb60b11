"""Conditions (16)-(18), λ1, λ2 and the gain synthesis."""

from __future__ import annotations

import math

from vatc.scenarios import load_scenario
from vatc.verification.conditions import check_conditions
from vatc.verification.synthesis import alpha_range, gain_infima, round_up, suggest


def test_paper_gains_fail_16(paper_result):
    c16 = paper_result.conditions["16"]
    assert math.isclose(c16.lhs, 900.0, rel_tol=1e-12)
    # α² λM{M} = 64 (21 + √401)/2 = 1312.8, certified within 1%
    true_rhs = 64 * (21 + math.sqrt(401)) / 2
    assert true_rhs <= c16.rhs <= 1.01 * true_rhs
    assert not c16.holds
    assert not paper_result.holds
    assert not paper_result.conditions["lambda1"].holds
    assert not paper_result.conditions["lambda2"].holds


def test_printed_17_is_weaker_than_lambda1(paper_result):
    # printed (17) subtracts what λ1 > 0 adds: with kv = 100 the printed form holds
    assert paper_result.conditions["17"].holds
    assert not paper_result.conditions["18"].holds


def test_suggested_gains_pass(paper_result):
    sc = paper_result.scenario
    sg = paper_result.suggestion
    assert sg.alpha_range is None  # kp = kv = 100: no α works
    passing = sc.replace(kp=sg.kp, kv=sg.kv)
    conds = check_conditions(passing, paper_result.constants)
    assert all(c.holds for c in conds.values())
    # and the infimum really is the edge: just below it λ1 or λ2 fails
    below = sc.replace(kp=sg.kp_min * (1 - 1e-6), kv=sg.kv)
    assert not check_conditions(below, paper_result.constants)["lambda2"].holds
    below = sc.replace(kp=sg.kp, kv=sg.kv_min * (1 - 1e-6))
    assert not check_conditions(below, paper_result.constants)["lambda1"].holds


def test_shipped_suggested_scenario_passes(suggested_result):
    assert suggested_result.holds
    sg = suggested_result.suggestion
    lo, hi = sg.alpha_range
    assert lo < suggested_result.scenario.alpha < hi


def test_infima_match_the_formulas(paper_result):
    c = paper_result.constants
    sc = paper_result.scenario
    lam, c1, v, eta = (c.interval(k)[1] for k in ("lambda_M", "c1", "dqd", "eta"))
    a, gbar = sc.alpha, sc.gamma_bar
    bracket = eta + a * c1 * (v + gbar)
    kp, kv = gain_infima(c, a, gbar)
    assert math.isclose(kv, a * lam + c1 * v + 0.5 * bracket, rel_tol=1e-12)
    assert math.isclose(kp, eta + bracket / (2 * a), rel_tol=1e-12)


def test_alpha_range_endpoints_are_sharp(suggested_result):
    c = suggested_result.constants
    sc = suggested_result.scenario
    lo, hi = alpha_range(c, sc.kp, sc.kv, sc.gamma_bar)
    for alpha, ok in (
        (lo * 1.001, True),
        (hi * 0.999, True),
        (lo * 0.99, False),
        (hi * 1.01, False),
    ):
        conds = check_conditions(sc.replace(alpha=alpha), c)
        assert all(x.holds for x in conds.values()) == ok


def test_round_up():
    assert round_up(1408.7372) == 1409.0
    assert round_up(1409.0) == 1410.0
    assert round_up(0.0123451) == 0.01235


def test_suggest_is_consistent_with_scenario_file(paper_result):
    sc = load_scenario("paper-suggested")
    sg = suggest(paper_result.constants, sc.alpha, sc.kp, sc.kv, sc.gamma_bar)
    assert sc.kp >= sg.kp_min and sc.kv >= sg.kv_min
