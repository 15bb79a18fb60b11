"""``vatc verify``: exit codes, JSON layout, Markdown report."""

from __future__ import annotations

import json

from click.testing import CliRunner

from vatc.cli import main

CONSTANTS = {"lambda_m", "lambda_M", "alpha_M", "c1", "c2", "c_g", "eta"}
CONDITIONS = {"16", "17", "18", "lambda1", "lambda2"}


def test_verify_paper_json_and_exit_code(tmp_path):
    report = tmp_path / "paper.md"
    res = CliRunner().invoke(
        main, ["verify", "--json", "-q", "--samples", "2000", "--report", str(report)]
    )
    assert res.exit_code == 1, res.output
    doc = json.loads(res.stdout)
    assert set(doc["constants"]) == CONSTANTS
    assert set(doc["conditions"]) == CONDITIONS
    for c in doc["constants"].values():
        assert c["lower"] <= c["upper"]
    assert doc["conditions"]["16"]["holds"] is False
    assert doc["lyapunov"]["printed"]["counterexample"] is True
    assert doc["invariance"] is not None
    assert "FAIL" in doc["verdict"]
    text = report.read_text()
    assert text.startswith("# vatc verify: paper") and "| 16 |" in text


def test_verify_suggested_text_exit_zero():
    res = CliRunner().invoke(
        main, ["verify", "paper-suggested", "--suggest", "-q", "--samples", "2000", "--no-run"]
    )
    assert res.exit_code == 0, res.output
    assert "every condition holds" in res.stdout and "suggested kp" in res.stdout


def test_verify_bad_input_exit_two(tmp_path):
    res = CliRunner().invoke(main, ["verify", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2
    (tmp_path / "file").write_text("")  # a folder that cannot be created: under a file
    res = CliRunner().invoke(main, ["verify", "-q", "--report", str(tmp_path / "file/x.md")])
    assert res.exit_code == 2
