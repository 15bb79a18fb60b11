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


def test_verify_rtol_and_budget_refused_as_one_line():
    for args in (
        ["--rtol", "nan"],
        ["--rtol", "2"],
        ["--rtol", "abc"],
        ["--budget", "0"],
        ["--budget", "-3s"],
        ["--budget", "ten"],
    ):
        res = CliRunner().invoke(main, ["verify", "-q", *args])
        assert res.exit_code == 2, (args, res.output)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("vatc: error:") and args[0] in lines[0]


def test_verify_three_link_holds_every_constant_converged():
    res = CliRunner().invoke(
        main, ["verify", "study-3link", "--json", "-q", "--samples", "1000", "--no-run"]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["status"] == "holds" and doc["holds"] is True
    assert all(c["converged"] for c in doc["constants"].values())
    # planar, absolute angles: the closed forms (αM by its search over one unit vector)
    methods = {k: c["method"] for k, c in doc["constants"].items()}
    assert methods["alpha_M"] == "closed form, z-search"
    assert {methods[k] for k in ("lambda_m", "lambda_M", "c1", "c2", "c_g")} == {"closed form"}
    assert all(c["status"] == "holds" for c in doc["conditions"].values())
    assert doc["sampled_data"]["status"] == "stable"


def test_verify_four_link_fails_at_a_small_budget_without_crashing():
    """A tiny budget: constants unconverged (valid bounds), λ1 < 0 even when attained.

    Relative angles: verified PD and trig q-box in sums of angles (the closed forms need
    absolute angles).
    """
    res = CliRunner().invoke(
        main,
        [
            "verify",
            "study-4link",
            "--set",
            "model.angles=relative",
            "--json",
            "-q",
            "--samples",
            "500",
            "--no-run",
            "--budget",
            "300",
        ],
    )
    assert res.exit_code == 1, res.output
    doc = json.loads(res.stdout)
    assert doc["status"] == "fails"
    assert doc["conditions"]["lambda1"]["status"] == "fails"
    assert doc["conditions"]["lambda1"]["margin_attained"] <= 0
    assert not doc["branch_and_bound"]["converged"]
    assert doc["constants"]["lambda_m"]["method"] == "verified PD"
    assert doc["constants"]["c2"]["method"] == "trig q-box"
    for c in doc["constants"].values():
        assert c["lower"] <= c["upper"]
