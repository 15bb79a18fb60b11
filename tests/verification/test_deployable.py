"""Gains for the sampled controller (``synthesis.deployable``): against closed forms on
hand-built constants, the conflict message, the CLI's ``--suggest --step``, ur5-certified."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner
from scipy.optimize import brentq

from vatc.cli import main
from vatc.scenarios import load_scenario
from vatc.verification.conditions import HOLDS, check_conditions
from vatc.verification.constants import Constant, Constants
from vatc.verification.sampled_data import check_sampled_data
from vatc.verification.synthesis import ROOM, deployable

GAMMA_BAR = 2.0


def constants(lam_m=0.05, lam_big=2.0, c1=1.5, dqd=1.0, eta=4.0) -> Constants:
    """Constants with certified = attained (no gap): the closed forms below are exact."""

    def c(name, value, kind="upper"):
        return Constant(name, name, value, value, kind=kind)

    return Constants(
        lambda_m=c("lambda_m", lam_m, "lower"),
        lambda_M=c("lambda_M", lam_big),
        alpha_M=c("alpha_M", 1.0),
        c1=c("c1", c1),
        c2=c("c2", 1.0),
        c_g=c("c_g", 1.0),
        dqd=c("dqd", dqd),
        ddqd=c("ddqd", 1.0),
        eta=c("eta", eta),
    )


def kv_star(k: Constants, a: float) -> float:
    """kv*(α) = αλM + c1‖q̇d‖ + ½[η + αc1(‖q̇d‖ + γ̄)] (λ1 > 0)."""
    lam, c1, v, eta = k.lambda_M.upper, k.c1.upper, k.dqd.upper, k.eta.upper
    return a * lam + c1 * v + 0.5 * (eta + a * c1 * (v + GAMMA_BAR))


def kp_star(k: Constants, a: float) -> float:
    """kp*(α) = η + [η + αc1(‖q̇d‖ + γ̄)]/(2α) (λ2 > 0)."""
    c1, v, eta = k.c1.upper, k.dqd.upper, k.eta.upper
    return eta + (eta + a * c1 * (v + GAMMA_BAR)) / (2 * a)


def scenario(kp: float, kv: float, alpha: float, step: float):
    return load_scenario("paper").replace(kp=kp, kv=kv, alpha=alpha, step=step, gamma_bar=GAMMA_BAR)


def passes(k: Constants, kp: float, kv: float, alpha: float, step: float) -> bool:
    conds = check_conditions(scenario(kp, kv, alpha, step), k)
    sampled = check_sampled_data(k, kp, kv, step).certified
    assert sampled is not None
    return all(c.status == HOLDS for c in conds.values()) and sampled.stable


def test_unconstrained_minimum_of_kp_plus_kv():
    # a short step: the least kp* + kv* over α is at α0 = √(η / (2(λM + ½c1(v + γ̄))))
    k = constants()
    step = 1e-4
    dep = deployable(k, GAMMA_BAR, step, alpha=4.0)
    g = dep.gains
    assert g is not None and not dep.clashes
    a0 = math.sqrt(4.0 / (2 * (2.0 + 0.5 * 1.5 * 3.0)))  # 0.7559
    assert g.alpha == pytest.approx(a0, rel=2e-3)
    assert g.kp_infimum == pytest.approx(kp_star(k, g.alpha), rel=1e-12)
    assert g.kv_infimum == pytest.approx(kv_star(k, g.alpha), rel=1e-12)
    assert passes(k, g.kp, g.kv, g.alpha, step)
    assert dep.loop is not None and dep.loop.stable
    # 1 % smaller fails one condition: λ2 (kp) or λ1 (kv)
    assert not passes(k, 0.99 * g.kp, g.kv, g.alpha, step)
    assert not passes(k, g.kp, 0.99 * g.kv, g.alpha, step)


def test_the_sampled_limit_moves_alpha_down():
    # at 20 ms: kv < 0.9·2λm/h = 4.5 binds; kv*(α) = 4.5 at α = (4.5 − c1 v − η/2)/(λM + ½c1(v + γ̄))
    k = constants()
    step = 0.02
    dep = deployable(k, GAMMA_BAR, step, alpha=4.0)
    g = dep.gains
    assert g is not None
    kv_room = ROOM * 2 * 0.05 / step
    a_hi = (kv_room - 1.5 - 2.0) / (2.0 + 0.5 * 1.5 * 3.0)  # 0.2353
    assert g.alpha == pytest.approx(a_hi, rel=2e-3)  # α is rounded to 4 digits
    assert kv_star(k, g.alpha) < g.kv < kv_room * 1.001
    assert g.kv * step / (2 * 0.05) < ROOM * 1.001  # 10 % room, to rounding
    assert passes(k, g.kp, g.kv, g.alpha, step)
    assert not passes(k, 0.99 * g.kp, g.kv, g.alpha, step)
    assert not passes(k, g.kp, 0.99 * g.kv, g.alpha, step)
    doc = dep.to_json()
    assert doc["found"] and doc["gains"]["kp"] == g.kp
    assert doc["sampled_limits"]["kv_max"] == pytest.approx(2 * 0.05 / step)


def test_longest_step_against_its_closed_form():
    # h_max = max over α of min(2λm/kv*, 2√(λm/kp*)), met where kv*(α)² = λm kp*(α)
    k = constants()
    lam_m = 0.05
    a_c = brentq(lambda a: kv_star(k, a) ** 2 - lam_m * kp_star(k, a), 1e-6, 10.0)
    h_max = 2 * lam_m / kv_star(k, a_c)
    dep = deployable(k, GAMMA_BAR, 0.01, alpha=4.0)
    assert dep.longest is not None
    assert dep.longest.max_step == pytest.approx(h_max, rel=1e-4)
    assert dep.longest.alpha == pytest.approx(a_c, rel=1e-2)
    # just below h_max gains exist (with less room); at 1.01 h_max none
    below = deployable(k, GAMMA_BAR, 0.99 * h_max, alpha=4.0)
    assert below.gains is not None and below.room > ROOM
    assert passes(k, below.gains.kp, below.gains.kv, below.gains.alpha, 0.99 * h_max)
    assert deployable(k, GAMMA_BAR, 1.01 * h_max, alpha=4.0).gains is None


def test_conflict_names_lambda1_and_the_sampled_loop_with_numbers():
    # c1‖q̇d‖ + η/2 = 30 + 2 = 32 > 2λm/h = 2·0.0155/0.001 = 31: no α helps
    k = constants(lam_m=0.0155, c1=30.0, dqd=1.0, eta=4.0)
    dep = deployable(k, GAMMA_BAR, 1e-3, alpha=4.0)
    assert dep.gains is None and dep.loop is None
    here, every = dep.clashes
    assert here.where == "at α = 4"
    assert here.low.source == "λ1 > 0" and here.low.gain == "kv"
    assert here.low.value == pytest.approx(kv_star(k, 4.0), rel=1e-12)
    assert here.high.value == pytest.approx(31.0, rel=1e-12)
    assert every.where == "for every α > 0"
    assert every.low.value == pytest.approx(32.0, rel=1e-3)  # the infimum over α
    assert every.high.value == pytest.approx(31.0, rel=1e-12)
    text = every.text()
    assert "λ1 > 0" in text and "needs kv > 32;" in text
    assert "the loop sampled at 1 ms needs kv < 31" in text
    # the longest step: where kv*(α)² = λm kp*(α), below 2λm/32 = 0.969 ms
    assert dep.longest is not None and dep.longest.max_step < 2 * 0.0155 / 32
    doc = dep.to_json()
    assert doc["found"] is False and doc["gains"] is None
    assert doc["conflicts"][1]["low"]["gain"] == "kv"
    assert doc["conflicts"][1]["high"]["value"] == pytest.approx(31.0)
    assert doc["longest_step"]["max_stable_step"] == dep.longest.max_step


def test_conflict_between_the_alpha_ranges():
    # kv*(α) < 2λm/h needs small α, kp*(α) < 4λm/h² large α: disjoint ranges
    k = constants(lam_m=5.0, lam_big=6.0, c1=1.0, dqd=1.0, eta=4.0)
    lam_m = 5.0
    a_c = brentq(lambda a: kv_star(k, a) ** 2 - lam_m * kp_star(k, a), 1e-6, 100.0)
    step = 1.05 * 2 * lam_m / kv_star(k, a_c)  # past h_max
    dep = deployable(k, GAMMA_BAR, step, alpha=1.0)
    assert dep.gains is None
    family = dep.clashes[-1]
    assert family.where == "for every α > 0" and family.low.gain == "α"
    assert family.low.value >= family.high.value  # α > a_lo and α < a_hi exclude each other
    # a_hi: kv*(α) = 2λm/h; a_lo: kp*(α) = 4λm/h² (to the grid's spacing of α)
    kv_max = 2 * lam_m / step
    a_hi = (kv_max - 1.0 - 2.0) / (6.0 + 0.5 * 3.0)
    a_lo = 2.0 / (kv_max**2 / lam_m - 4.0 - 1.5)
    assert family.high.value == pytest.approx(a_hi, rel=0.02)
    assert family.low.value == pytest.approx(a_lo, rel=0.02)


def test_no_positive_lambda_m_is_a_note():
    dep = deployable(constants(lam_m=-0.3), GAMMA_BAR, 1e-3, alpha=4.0)
    assert dep.gains is None and dep.longest is None and "not positive" in (dep.note or "")


def _verify(*args: str) -> tuple[int, dict]:
    res = CliRunner().invoke(
        main, ["verify", "--suggest", "--json", "-q", "--no-run", "--samples", "100", *args]
    )
    return res.exit_code, json.loads(res.stdout) if res.stdout.startswith("{") else res.output


def test_cli_suggest_with_step():
    code, doc = _verify("--step", "0.001")
    assert code == 1  # the paper's own gains fail (16); the suggestion does not change that
    dep = doc["suggestion"]["deployable"]
    assert dep["step"] == 0.001 and dep["found"] is True
    g = dep["gains"]
    assert g["kv"] < dep["sampled_limits"]["kv_max"] and g["max_stable_step"] > 0.001
    assert dep["sampled_check"]["stable"] is True
    assert dep["sampled_check"]["kp"] == g["kp"] and dep["conflicts"] == []
    # the paper arm at 2 ms: λ1 > 0 needs kv > c1‖q̇d‖ + η/2 ≈ 676 for every α, 2λm/h = 487
    code, doc = _verify("--step", "0.002")
    dep = doc["suggestion"]["deployable"]
    assert dep["found"] is False and dep["gains"] is None
    every = dep["conflicts"][-1]
    assert every["where"] == "for every α > 0" and every["low"]["gain"] == "kv"
    assert every["high"]["value"] == pytest.approx(2 * 0.4872237 / 0.002, rel=1e-6)
    assert every["low"]["value"] > every["high"]["value"]
    assert 0.001 < dep["longest_step"]["max_stable_step"] < 0.002
    res = CliRunner().invoke(main, ["verify", "--suggest", "-q", "--no-run", "--step", "0.002"])
    assert "No gains of the family" in res.stdout and "needs kv <" in res.stdout
    assert "Longest step at which some gains of the family pass" in res.stdout


def test_cli_bad_step_is_exit_two():
    res = CliRunner().invoke(main, ["verify", "--suggest", "-q", "--step", "-1"])
    assert res.exit_code == 2


# -- the shipped ur5-certified (cheap checks; the verify of the UR5 takes minutes) ----------

UR5_LAMBDA_M = 0.0158243  # attained λm{M} of the UR5: the certified bound lies below it


def test_ur5_certified_loads_with_ur5s_arm_and_a_step_that_divides_the_horizon():
    sc, base = load_scenario("ur5-certified"), load_scenario("ur5")
    assert sc.model == base.model and sc.trajectory == base.trajectory
    assert (sc.q0, sc.theta_hat0, sc.gamma, sc.horizon) == (
        base.q0,
        base.theta_hat0,
        base.gamma,
        base.horizon,
    )
    assert (sc.kp, sc.kv, sc.alpha) != (base.kp, base.kv, base.alpha)
    steps = sc.horizon / sc.step
    assert abs(steps - round(steps)) < 1e-9 * steps
    # the sampled-data check needs kv < 2λm/h: with the attained λm it holds with room
    assert sc.kv * sc.step / (2 * UR5_LAMBDA_M) < 0.9
    assert sc.kp < 2 * sc.kv / sc.step


def test_ur5_certified_converges_in_cosim():
    # the whole 10 s run (40 000 steps of 0.25 ms): q̃ falls from 0.37 rad to about 1e-3, with
    # torques a real UR5 can give (its joints: 150 N·m at most)
    res = CliRunner().invoke(main, ["cosim", "ur5-certified", "--json", "-q"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    run = doc["runs"]["cosim"]
    assert doc["steps"] == 40_000 and run["diverged_at"] is None
    assert run["metrics"]["final_error"] < 0.01 * run["metrics"]["initial_error"]
    assert max(run["metrics"]["max_abs_tau"]) < 150.0
    assert run["max_speed"] < load_scenario("ur5-certified").gamma_bar


def test_an_unbounded_constant_is_a_note_not_a_crash():
    # a search stopped at its budget before any bound: λM = inf (seen on the UR5 under load)
    import dataclasses

    k = constants()
    k = dataclasses.replace(k, lambda_M=dataclasses.replace(k.lambda_M, certified=math.inf))
    dep = deployable(k, GAMMA_BAR, 1e-3, alpha=4.0)
    note = dep.note or ""
    assert dep.gains is None and k.lambda_M.symbol in note and "no finite" in note
    from vatc.verification.synthesis import suggest

    sg = suggest(k, 4.0, 100.0, 10.0, GAMMA_BAR, step=1e-3)
    assert math.isinf(sg.kv) and sg.deployable is not None and sg.deployable.note


def test_a_family_without_any_certified_h_star_is_reported(paper_result):
    # every gain set of the scan failed its premises (an unbounded λM): h* = 0, no division
    import dataclasses

    from vatc.verification import report as rep
    from vatc.verification.sampled_certified import FamilyBest

    result = dataclasses.replace(paper_result, family=FamilyBest(0.0, 1.0, 1.0, 1.0, 2448))
    text = rep.to_text(result, with_suggestion=True)
    assert "none of the 2448 gain sets tried has a certified h*" in text
