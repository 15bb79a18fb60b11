"""Sampled-data check: ZOH discretisation, Jury's criterion, the paper figures, co-simulation."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.linalg import expm

from vatc.cli import main
from vatc.scenarios import load_scenario
from vatc.verification import report as rep
from vatc.verification.sampled_data import (
    check_sampled_data,
    closed_loop_matrix,
    max_stable_step,
    spectral_radius,
    worst_radius,
)


def _zoh_by_expm(kp: float, kv: float, m: float, h: float) -> np.ndarray:
    """Closed-loop matrix from the matrix exponential of the augmented system (x, u)."""
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0  # ė
    aug[1, 2] = 1.0 / m  # ë = u/m
    phi = expm(aug * h)
    ad, bd = phi[:2, :2], phi[:2, 2:]
    return ad + bd @ np.array([[-kp, -kv]])


def _jury_stable(kp: float, kv: float, m: float, h: float) -> bool:
    """Jury for z² − T z + D (a = h²kp/m, b = h kv/m; T = 2 − a/2 − b, D = 1 − b + a/2):
    1 − T + D = a > 0, 1 + T + D = 4 − 2b > 0, |D| < 1 ⟺ a/2 < b (D > −1 follows from b < 2)."""
    a, b = h * h * kp / m, h * kv / m
    return a > 0 and b < 2 and a / 2 < b


def _jury_max_step(kp: float, kv: float, m_lo: float) -> float:
    """h_max = min(2m/kv, 2kv/kp), worst at the smallest m."""
    return min(2 * m_lo / kv, 2 * kv / kp)


def test_zoh_matrix_matches_the_matrix_exponential():
    rng = np.random.default_rng(1)
    for _ in range(20):
        kp, kv, m, h = rng.uniform(1, 2000), rng.uniform(1, 2000), rng.uniform(0.1, 30), 1e-3
        np.testing.assert_allclose(
            closed_loop_matrix(kp, kv, m, h), _zoh_by_expm(kp, kv, m, h), rtol=1e-12, atol=1e-15
        )


def test_trace_and_determinant_closed_forms():
    kp, kv, m, h = 1409.0, 1692.0, 0.4872, 1e-3
    a_mat = closed_loop_matrix(kp, kv, m, h)
    a, b = h * h * kp / m, h * kv / m
    assert np.trace(a_mat) == pytest.approx(2 - a / 2 - b, rel=1e-13)
    assert np.linalg.det(a_mat) == pytest.approx(1 - b + a / 2, rel=1e-12)


def test_pure_damping_limit():
    # kp = 0: eigenvalues 1 (position is not fed back) and 1 − kv h/m; the velocity mode is
    # stable exactly when kv·h/m < 2
    m, h = 0.5, 1e-3
    for b in (0.3, 1.0, 1.9, 1.999, 2.001, 2.5, 4.0):
        kv = b * m / h
        eig = np.sort(np.linalg.eigvals(closed_loop_matrix(0.0, kv, m, h)).real)
        np.testing.assert_allclose(eig, np.sort([1.0, 1.0 - b]), atol=1e-12)
        rho = float(spectral_radius(0.0, kv, m, h))
        assert rho == pytest.approx(max(1.0, abs(1 - b)), abs=1e-12)
        assert (abs(1 - b) < 1) == (b < 2)
    # never strictly stable: no stable step at all
    assert max_stable_step(0.0, 100.0, 0.5, 20.0, 1e-3) is None


def test_spectral_radius_agrees_with_jury():
    rng = np.random.default_rng(2)
    verdicts = []
    for _ in range(2000):
        kp, kv = 10 ** rng.uniform(0, 6), 10 ** rng.uniform(0, 4)
        m, h = 10 ** rng.uniform(-1, 1.5), 10 ** rng.uniform(-5, -1)
        rho = float(spectral_radius(kp, kv, m, h))
        if abs(rho - 1) < 1e-6:
            continue  # too close to the boundary for floating point to decide
        assert (rho < 1) == _jury_stable(kp, kv, m, h), (kp, kv, m, h, rho)
        verdicts.append(rho < 1)
    assert len(verdicts) > 1500 and 100 < sum(verdicts) < len(verdicts) - 100


@pytest.mark.parametrize(
    "kp, kv, m_lo, m_hi",
    [
        (100.0, 100.0, 0.4872237, 20.52558),  # paper: 2m/kv binds
        (1409.0, 1692.0, 0.4872237, 20.52558),  # paper-suggested
        (1e6, 10.0, 0.5, 20.0),  # 2kv/kp binds (|det| < 1)
    ],
)
def test_max_stable_step_matches_the_closed_form(kp, kv, m_lo, m_hi):
    h = max_stable_step(kp, kv, m_lo, m_hi, 1e-3)
    assert h == pytest.approx(_jury_max_step(kp, kv, m_lo), rel=1e-9)
    assert worst_radius(kp, kv, m_lo, m_hi, h * (1 - 1e-6))[0] < 1
    assert worst_radius(kp, kv, m_lo, m_hi, h * (1 + 1e-6))[0] > 1


def test_worst_inertia_is_searched_not_assumed():
    # light damping: at the largest inertia the poles are nearly undamped, so the worst ρ is
    # at λM, not λm; a dense grid agrees with the reported worst
    kp, kv, lo, hi, h = 100.0, 1.0, 0.4872237, 20.52558, 1e-3
    rho, m = worst_radius(kp, kv, lo, hi, h)
    assert m == hi
    dense = np.linspace(lo, hi, 20001)
    assert rho == pytest.approx(spectral_radius(kp, kv, dense, h).max(), rel=1e-12)
    # high gains on a small inertia: the worst is at λm
    assert worst_radius(1409.0, 1692.0, lo, hi, h)[1] == lo


def test_paper_gains_are_stable_at_one_ms(paper_result):
    sd = paper_result.sampled_data
    assert sd.certified.step == 1e-3
    assert sd.stable and sd.certified.spectral_radius < 1
    lam_m = paper_result.constants.lambda_m.certified
    assert sd.certified.max_stable_step == pytest.approx(2 * lam_m / 100.0, rel=1e-9)
    assert "WARNING" not in rep.verdict(paper_result)


def test_suggested_gains_are_unstable_at_one_ms(paper_result):
    # the paper scenario's step is 1 ms; its --suggest gains are kp = 1409, kv = 1692
    sg = paper_result.sampled_data.suggested
    assert (sg.kp, sg.kv) == (1409.0, 1692.0)
    assert sg.spectral_radius > 1 and not sg.stable
    assert 0.5e-3 < sg.max_stable_step < 1e-3
    doc = rep.to_json(paper_result)["sampled_data"]
    assert doc["suggested"]["max_stable_step"] == sg.max_stable_step
    text = rep.to_text(paper_result, with_suggestion=True)
    assert "Sampled-data implementation (FMU step h)" in text
    assert "suggested gains are UNSTABLE" in text


def test_shipped_suggested_scenario_runs_at_its_own_step(suggested_result):
    sd = suggested_result.sampled_data
    assert suggested_result.scenario.step == 0.5e-3
    assert sd.stable and sd.attained.stable
    assert sd.certified.step < sd.certified.max_stable_step < 1e-3
    assert "WARNING" not in rep.verdict(suggested_result)


def test_warning_at_one_ms_and_json_layout(suggested_result):
    sc = suggested_result.scenario.replace(step=1e-3)
    sd = check_sampled_data(suggested_result.constants, sc.kp, sc.kv, sc.step)
    result = dataclasses.replace(suggested_result, scenario=sc, sampled_data=sd)
    assert result.holds  # the theorem's conditions still hold ...
    line = rep.verdict(result)  # ... but the verdict warns
    assert "every condition holds" in line
    assert "WARNING: at h = 1 ms the sampled loop is unstable" in line and "0.5759 ms" in line
    doc = rep.to_json(result)["sampled_data"]
    assert {"step", "spectral_radius", "stable", "max_stable_step", "worst_inertia"} <= set(doc)
    assert doc["step"] == 1e-3 and doc["stable"] is False and doc["spectral_radius"] > 1
    assert doc["worst_inertia"] == suggested_result.constants.lambda_m.certified
    md = rep.to_markdown(result)
    assert "## Sampled-data implementation (FMU step h)" in md and "WARNING" in md


def test_cli_exit_code_is_unchanged_by_the_warning(tmp_path):
    # paper-suggested at 1 ms: every theorem condition holds (exit 0), the loop is unstable
    src = resources.files("vatc.scenarios").joinpath("paper-suggested.toml").read_text()
    src = src.replace("step = 0.0005 ", "step = 0.001  ", 1)
    path = tmp_path / "one-ms.toml"
    path.write_text(src, encoding="utf-8")
    assert load_scenario(str(path)).step == 1e-3
    res = CliRunner().invoke(main, ["verify", str(path), "-q", "--samples", "2000", "--no-run"])
    assert res.exit_code == 0, res.output
    assert "WARNING: at h = 1 ms" in res.stdout


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from vatc.fmu_build import build_fmus

    return build_fmus(load_scenario("paper-suggested"), tmp_path_factory.mktemp("fmus"))


@pytest.mark.parametrize("step, diverges", [(1e-3, True), (0.5e-3, False)])
def test_cosim_agrees(fmus, step, diverges):
    from vatc.cosim.master import Master

    sc = load_scenario("paper-suggested").replace(horizon=1.5)
    with Master(sc, fmus.controller, fmus.plant, step=step) as master:
        result = master.run(progress=False)
    assert (result.diverged_at is not None) == diverges
    if not diverges:
        assert math.isfinite(result.max_speed()) and result.max_speed() < sc.gamma_bar


def test_unusable_lambda_m_is_undecided_not_a_crash(paper_result):
    """A search stopped at its budget may certify λm ≤ 0 (a valid, useless lower bound)."""
    consts = dataclasses.replace(
        paper_result.constants,
        lambda_m=dataclasses.replace(paper_result.constants.lambda_m, certified=-0.406),
    )
    sd = check_sampled_data(consts, 1409.0, 1692.0, 5e-4, (1409.0, 1692.0))
    assert sd.stable is None and sd.status == "undecided"
    assert sd.certified is None and sd.suggested is None and "not positive" in sd.note
    assert sd.attained is not None and sd.attained.stable  # the attained range still works
    result = dataclasses.replace(paper_result, constants=consts, sampled_data=sd)
    text = rep.to_text(result, with_suggestion=True)
    assert "sampled-data check UNDECIDED" in text
    assert rep.to_json(result)["sampled_data"]["status"] == "undecided"
    assert "not positive" in text  # positive definiteness not claimed either
