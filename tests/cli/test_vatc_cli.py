"""The vatc command group: help, version, scenario show, model check, bad input (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

from vatc import __version__
from vatc.cli import main
from vatc.scenarios import load_scenario, scenario_text


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


def test_help_lists_the_commands(runner):
    result = runner.invoke(main, ["--help"])
    assert result.exit_code == 0
    commands = result.stdout.split("Commands:")[1].split()
    for name in ("verify", "simulate", "compare", "fmu", "cosim", "model", "scenario"):
        assert name in commands


def test_version(runner):
    result = runner.invoke(main, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"vatc, version {__version__}"


def test_scenario_show_round_trips(runner, tmp_path):
    result = runner.invoke(main, ["scenario", "show", "paper"])
    assert result.exit_code == 0
    assert result.stdout == scenario_text("paper")[1]
    path = tmp_path / "copy.toml"
    path.write_text(result.stdout, encoding="utf-8")
    copy = load_scenario(str(path))
    assert copy.name == "copy"  # the copy is named after its file, not "paper"
    assert copy.replace(source="paper", name="paper") == load_scenario("paper")


def test_python_m_vatc_help():
    out = subprocess.run(
        [sys.executable, "-m", "vatc", "--help"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0
    assert "Usage:" in out.stdout and "verify" in out.stdout


def test_model_check_table(runner):
    result = runner.invoke(main, ["model", "check", "paper", "--samples", "50"])
    assert result.exit_code == 0, result.output
    out = result.stdout
    for name in ("P1", "P2 symmetric", "P2 pos. definite", "P5", "linearity"):
        assert name in out
    assert "Printed vs derived" in out and "dq_d1^2" in out and "YES" in out


def test_model_check_json(runner):
    result = runner.invoke(main, ["model", "check", "paper-literal", "--json", "--samples", "50"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["scenario"] == "paper-literal" and data["samples"] == 50
    assert data["all_hold"] is True
    assert {c["name"] for c in data["checks"]} == {
        "P1", "P2 symmetric", "P2 pos. definite", "P5", "linearity",
    }  # fmt: skip
    own, variant = data["printed_vs_derived"]
    assert [(t["quantity"], t["row"], t["term"]) for t in own["terms"] if t["differs"]] == [
        ("Phi_d", 2, "dq_d1^2")
    ]
    assert variant["l1"] != variant["l2"]
    assert any(t["quantity"] == "Lambda" and t["differs"] for t in variant["terms"])


def test_model_check_other_arm_has_no_printed_table(runner, tmp_path):
    text = scenario_text("paper")[1].replace('unknown = ["m2"]', 'unknown = ["m1", "m2"]')
    text = text.replace("theta_hat = [7.0]", "theta_hat = [1.0, 7.0]")
    text = text.replace("gamma = [2.0]", "gamma = [2.0, 2.0]")
    path = tmp_path / "two.toml"
    path.write_text(text, encoding="utf-8")
    result = runner.invoke(main, ["model", "check", str(path), "--json", "--samples", "20"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["printed_vs_derived"] is None and data["all_hold"]


def _write(tmp_path, old: str, new: str) -> str:
    text = scenario_text("paper")[1]
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return str(path)


BAD = {
    "nonlinear theta": ('unknown = ["m2"]', 'unknown = ["lc2"]', "unknown"),
    "unknown parameter": ('unknown = ["m2"]', 'unknown = ["m3"]', "model.unknown"),
    "zero mass": ("{ m = 1.0, l = 1.0,", "{ m = 0.0, l = 1.0,", "model.links[1].m"),
    "negative length": ("{ m = 10.0, l = 1.0,", "{ m = 10.0, l = -1.0,", "model.links[2].l"),
    "nan gain": ("kp = 100.0", "kp = nan", "gains.kp"),
    "wrong size": ("q = [1.0, 0.1]", "q = [1.0, 0.1, 0.2]", "initial.q"),
    "unknown key": ("kp = 100.0", "kp = 100.0\nki = 1.0", "gains.ki"),
    "missing field": ("horizon = 10.0", "", "horizon"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_scenario_exit_2_one_line(runner, tmp_path, case):
    old, new, field = BAD[case]
    result = runner.invoke(main, ["model", "check", _write(tmp_path, old, new)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("vatc: error: ") and f"{field}: expected" in lines[0]
    assert result.stdout == ""


@pytest.mark.parametrize(
    "args, field",
    [
        (["model", "check", "--samples", "0"], "--samples"),
        (["model", "check", "--samples", "many"], "--samples"),
        (["model", "check", "--seed", "-1"], "--seed"),
        (["model", "check", "no-such-scenario"], "scenario"),
        (["scenario", "show", "no-such-scenario"], "scenario"),
    ],
)
def test_bad_arguments_exit_2_one_line(runner, args, field):
    result = runner.invoke(main, args)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"vatc: error: {field}: expected")


def test_bad_input_in_a_real_process_has_no_traceback(tmp_path):
    text = scenario_text("paper")[1].replace('unknown = ["m2"]', 'unknown = ["m2", "lc2"]')
    text = text.replace("theta_hat = [7.0]", "theta_hat = [7.0, 1.0]")
    path = tmp_path / "nonlinear.toml"
    path.write_text(text.replace("gamma = [2.0]", "gamma = [2.0, 2.0]"), encoding="utf-8")
    out = subprocess.run(
        [sys.executable, "-m", "vatc", "model", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert out.stdout == ""
    assert "Traceback" not in out.stderr
    assert out.stderr.count("\n") == 1 and "unknown: expected" in out.stderr
