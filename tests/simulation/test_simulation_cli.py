"""``vatc simulate`` / ``vatc compare`` end to end: output shapes, exit codes, bad input."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.simulation.metrics import METRIC_KEYS
from vatc.simulation.results import read_csv


def run(*args: str):
    return CliRunner().invoke(main, list(args))


def test_simulate_csv_and_json_shape(short_paper, tmp_path):
    out = tmp_path / "run.csv"
    result = run("simulate", str(short_paper), "--csv", str(out), "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["scenario"] == "short" and list(data["runs"]) == ["scenario"]
    run_ = data["runs"]["scenario"]
    assert set(METRIC_KEYS) <= set(run_["metrics"])
    assert run_["diverged_at"] is None
    cols = read_csv(out)
    expected = ["time"] + [f"{k}[{i}]" for k in ("q", "dq", "q_ref", "e", "tau") for i in (1, 2)]
    assert list(cols) == expected + ["theta_hat[1]"]
    assert len(cols["time"]) == 501  # 0.5 s on the 1 ms grid, both ends
    np.testing.assert_allclose(np.diff(cols["time"]), 1e-3, rtol=1e-9)
    np.testing.assert_allclose(cols["e[1]"], cols["q[1]"] - cols["q_ref[1]"], atol=1e-12)
    assert cols["theta_hat[1]"][0] == 7.0
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_simulate_table(short_paper):
    result = run("simulate", str(short_paper))
    assert result.exit_code == 0, result.output
    assert "IAE" in result.stdout and "max ‖q̇‖" in result.stdout


def test_compare_json_shape(short_paper):
    result = run("compare", str(short_paper), "--json", "--sigma", "0.5")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["scenario"] == "short"
    assert list(data["runs"]) == ["variant", "traditional", "sigma"]
    for run_ in data["runs"].values():
        assert set(METRIC_KEYS) <= set(run_["metrics"])


def test_compare_plot(short_paper, tmp_path):
    pytest.importorskip("matplotlib")
    result = run("compare", str(short_paper), "--plot", str(tmp_path / "figs"))
    assert result.exit_code == 0, result.output
    pngs = sorted(p.name for p in (tmp_path / "figs").glob("*.png"))
    assert pngs == ["short-fig2-tracking-error.png", "short-fig3-parameter-estimate.png"]


def test_compare_cosim_runs_both_laws_through_the_fmus(short_paper, tmp_path):
    # The real path: FMUs built and co-simulated, metrics of both laws, one recording.
    rrd = tmp_path / "run.rrd"
    result = run("compare", str(short_paper), "--cosim", "--rrd", str(rrd), "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)["runs"]
    assert set(report) == {"variant", "traditional"}
    assert report["variant"]["diverged_at"] is None
    # Same start, same reference: the laws differ only through λ(t), so the IAEs differ.
    assert report["variant"]["metrics"]["iae"] != report["traditional"]["metrics"]["iae"]
    assert rrd.stat().st_size > 0


def test_plot_without_matplotlib_exit_2(short_paper, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    result = run("compare", str(short_paper), "--plot", str(tmp_path / "figs"))
    assert result.exit_code == 2
    assert "matplotlib" in result.stderr and "Traceback" not in result.output
    assert not (tmp_path / "figs").exists()


def test_divergent_scenario_keeps_records(tmp_path):
    # paper-literal (arm upright) with tiny gains: the arm falls, q̇ leaves 10·γ̄ at t ≈ 2.57 s
    from vatc.scenarios import scenario_text

    text = scenario_text("paper-literal")[1].replace("kp = 100.0", "kp = 0.01")
    path = tmp_path / "falling.toml"
    path.write_text(text.replace("kv = 100.0", "kv = 0.01"))
    out = tmp_path / "falling.csv"
    result = run("simulate", str(path), "--csv", str(out))
    assert result.exit_code == 1
    assert "diverged at t = 2.5" in result.stderr
    assert "Traceback" not in result.output
    cols = read_csv(out)
    assert 2.5 < cols["time"][-1] < 2.6
    speed = np.hypot(cols["dq[1]"], cols["dq[2]"])
    assert speed[-1] > 150 and np.all(speed[:-1] <= 150)


BAD = {
    "missing field": (lambda t: t.replace("kp = 100.0\n", ""), "gains.kp"),
    "wrong type": (lambda t: t.replace("kp = 100.0", 'kp = "100"'), "gains.kp"),
    "negative gain": (lambda t: t.replace("kv = 100.0", "kv = -1.0"), "gains.kv"),
    "negative gamma": (lambda t: t.replace("gamma = [2.0]", "gamma = [-2.0]"), "gains.gamma"),
    "negative mass": (lambda t: t.replace("m = 10.0", "m = -10.0"), "model.links[2].m"),
    "unknown top key": (lambda t: "foo = 1\n" + t, "foo"),
    "unknown gains key": (lambda t: t.replace("kp = 100.0", "kp = 100.0\nkq = 1.0"), "gains.kq"),
    "wrong length": (lambda t: t.replace("q = [1.0, 0.1]", "q = [1.0]"), "initial.q"),
    "too fast trajectory": (
        lambda t: t.replace("amplitude = 1.0", "amplitude = 3.0"),
        "trajectory",
    ),
    "bad schedule": (lambda t: t.replace("b = 1.0", "b = -1.0"), "lambda_schedule.b"),
    "negative horizon": (lambda t: t.replace("horizon = 10.0", "horizon = -1.0"), "horizon"),
    "step not dividing horizon": (lambda t: t.replace("step = 0.001", "step = 0.3"), "step"),
    "invalid toml": (lambda t: t + "\n[gains\n", "toml"),
    "bad plant parameter": (
        lambda t: t + "\n[plant]\nparameters = { m7 = 1.0 }\n",
        "plant.parameters",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
@pytest.mark.parametrize("command", ["simulate", "compare"])
def test_bad_scenario_one_line_exit_2(tmp_path, paper_text, case, command):
    edit, key = BAD[case]
    path = tmp_path / "bad.toml"
    text = paper_text()
    bad = edit(text)
    assert bad != text
    path.write_text(bad)
    result = run(command, str(path))
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"vatc: error: {path}: {key}"), lines[0]
    assert "expected" in lines[0]


def test_missing_file_exit_2(tmp_path):
    result = run("simulate", str(tmp_path / "nope.toml"))
    assert result.exit_code == 2 and "scenario" in result.stderr


def test_bad_options_exit_2(short_paper):
    assert run("simulate", str(short_paper), "--dq-noise", "-1").exit_code == 2
    assert run("simulate", str(short_paper), "--traditional", "--sigma", "1").exit_code == 2
    assert run("compare", str(short_paper), "--rrd", "x.rrd").exit_code == 2


@pytest.mark.parametrize(
    "option", [["--sigma", "0.1"], ["--dq-noise", "0.05"], ["--ode-rtol", "1e-6"]]
)
def test_compare_cosim_refuses_reference_only_options(short_paper, option):
    result = run("compare", str(short_paper), "--cosim", *option)
    assert result.exit_code == 2
    assert f"{option[0]}: expected to be used without --cosim" in result.stderr
    assert "Traceback" not in result.output
