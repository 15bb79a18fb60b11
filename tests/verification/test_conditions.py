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


def test_three_answers_on_a_borderline_kv(paper_result):
    """kv = 1691 (paper-suggested's kv − 1): λ1 ≈ +0.48 with the exact constants.

    At the default tolerance the certified λ1 is negative while the attained one is
    positive: undecided, never "fails"; a tighter tolerance decides it.
    """
    from vatc.verification.conditions import overall

    sc = load_scenario("paper-suggested").replace(kv=1691.0)
    conds = check_conditions(sc, paper_result.constants)
    lam1 = conds["lambda1"]
    assert lam1.status == "undecided" and lam1.margin <= 0 < lam1.margin_attained
    assert overall(conds) == "undecided"
    # the exact λ1 from the closed forms lies in the reported range
    lam_m, c1, v = (21 + math.sqrt(401)) / 2, 10.0, 2 * math.pi
    eta = 10 * math.sqrt(2) * v**2 * 2 + 107.91
    exact = 1691.0 - 8 * lam_m - c1 * v - 0.5 * (eta + 8 * c1 * (v + 15.0))
    assert lam1.margin <= exact <= lam1.margin_attained and exact > 0
    # far from the edge the answers are holds and fails
    assert check_conditions(sc.replace(kv=1800.0), paper_result.constants)["lambda1"].holds
    far = check_conditions(sc.replace(kv=1500.0), paper_result.constants)["lambda1"]
    assert far.status == "fails"


def test_tighter_rtol_decides_the_borderline():
    from click.testing import CliRunner

    from vatc.cli import main

    path_args = ["verify", "paper-suggested", "-q", "--no-run", "--samples", "500"]
    # the override mechanism of the cli helper may not be merged yet: write a scenario file
    import tempfile
    from importlib import resources

    text = (resources.files("vatc.scenarios") / "paper-suggested.toml").read_text()
    text = text.replace("kv = 1692.0", "kv = 1691.0")
    with tempfile.TemporaryDirectory() as tmp:
        path = f"{tmp}/borderline.toml"
        with open(path, "w") as f:
            f.write(text)
        path_args[1] = path
        loose = CliRunner().invoke(main, path_args)
        tight = CliRunner().invoke(main, [*path_args, "--rtol", "1e-5"])
    assert loose.exit_code == 3, loose.output
    assert "UNDECIDED" in loose.stdout and "--rtol" in loose.stdout
    assert tight.exit_code == 0, tight.output
