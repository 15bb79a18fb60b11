"""``vatc cosim`` and ``compare_cosim``: CSV columns, the rrd read back, faults, bad FMUs."""

from __future__ import annotations

import json
import stat
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.simulation.results import read_csv

COLUMNS = [
    "time", "q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "q_ref[2]", "e[1]", "e[2]",
    "tau[1]", "tau[2]", "theta_hat[1]", "V",
]  # fmt: skip


def _invoke(*args):
    return CliRunner().invoke(main, ["cosim", *map(str, args)])


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, short_toml, fmus):
    out = tmp_path_factory.mktemp("cosim-out")
    csv, rrd = out / "run.csv", out / "run.rrd"
    res = _invoke(short_toml, "--csv", csv, "--rrd", rrd, "--json",
                  "--controller", fmus.controller, "--plant", fmus.plant)  # fmt: skip
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout), csv, rrd


def test_csv_has_the_documented_columns(short_run):
    report, csv, _ = short_run
    data = read_csv(csv)
    assert list(data) == COLUMNS
    assert len(data["time"]) == 501 == report["steps"] + 1
    np.testing.assert_allclose(data["time"], np.arange(501) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(data["e[1]"], data["q[1]"] - data["q_ref[1]"], atol=1e-12)
    run = report["runs"]["cosim"]
    assert data["V"][0] == pytest.approx(run["V_initial"])
    assert run["fault"] is None
    assert set(run["metrics"]) >= {"iae", "ise", "max_error", "final_error"}


def test_effort_metrics_match_the_csv(short_run):
    # max |τ_i|, ∫‖τ‖²dt and RMS ‖τ‖ recomputed from the CSV's tau columns (its own rule:
    # the trapezoid written out here, max and sqrt by numpy)
    report, csv, _ = short_run
    data = read_csv(csv)
    effort = report["runs"]["cosim"]["metrics"]
    tau = np.column_stack([data["tau[1]"], data["tau[2]"]])
    assert effort["max_abs_tau"] == [float(np.max(np.abs(tau[:, i]))) for i in range(2)]
    square = (tau**2).sum(axis=1)
    midpoints = np.sum(np.diff(data["time"]) * (square[1:] + square[:-1]) / 2)
    assert effort["tau_ise"] == pytest.approx(midpoints, rel=1e-12)
    assert effort["rms_tau"] == pytest.approx(np.sqrt(midpoints / 0.5), rel=1e-12)
    assert effort["tau_ise"] > 0


def test_rrd_holds_every_entity_with_one_row_per_step(short_run, rrd_rows, series):
    _, _, rrd = short_run
    rows = rrd_rows(rrd)
    for path in series:
        assert rows.get(path) == 501, (path, rows.get(path))
    from rerun.chunk import RrdReader

    assert RrdReader(rrd).blueprints(), "the recording carries its blueprint"
    assert not list(rrd.parent.glob(".*.tmp")), "no temporary file left"
    from vatc.outputs import file_mode

    assert stat.S_IMODE(rrd.stat().st_mode) == file_mode(), "the umask's mode, not mkstemp's"


def test_plant_discard_stops_cleanly_with_traces_saved(tmp_path, fmus, rrd_rows):
    """A torque disturbance of 1e100 N·m (the largest a scenario takes): the plant's state
    overflows, it returns fmi2Discard."""
    from vatc.scenarios import scenario_text

    _, text = scenario_text("paper")
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n[plant.disturbance]\namplitude = [1e100, 0.0]\nomega = 1.0\n")
    csv, rrd = tmp_path / "bad.csv", tmp_path / "bad.rrd"
    res = _invoke(bad, "--csv", csv, "--rrd", rrd)
    assert res.exit_code == 1, res.output
    assert "plant FMU: fmi2DoStep returned fmi2Discard at t = " in res.stderr
    assert "became" in res.stderr and "Traceback" not in res.output
    data = read_csv(csv)
    assert 1 <= len(data["time"]) < 10
    assert np.isfinite(np.column_stack(list(data.values()))).all()
    rows = rrd_rows(rrd)
    assert rows["/joint1/q"] == len(data["time"])
    assert rows["/events"] == 1


@pytest.mark.parametrize(
    "case, expected",
    [
        ("missing", "--controller: expected the path of an existing .fmu file"),
        ("text", "--controller: expected an FMU (a zip archive with modelDescription.xml)"),
        ("empty_zip", "--controller: expected an FMU with a readable modelDescription.xml"),
        ("swapped", "--controller: expected a controller FMU with the inputs q, dq, q_ref"),
        ("alone", "--controller/--plant: expected both FMUs or neither"),
    ],
)
def test_bad_fmus_give_one_line_and_exit_2(tmp_path, fmus, case, expected):
    plant = fmus.plant
    if case == "missing":
        controller = tmp_path / "nope.fmu"
    elif case == "text":
        controller = tmp_path / "c.fmu"
        controller.write_text("not a zip")
    elif case == "empty_zip":
        controller = tmp_path / "c.fmu"
        with zipfile.ZipFile(controller, "w") as z:
            z.writestr("readme.txt", "no model description")
    else:
        controller = fmus.plant
    args = ["--controller", controller] + ([] if case == "alone" else ["--plant", plant])
    res = _invoke(*args)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vatc: error: " + expected), lines


def test_step_that_does_not_divide_the_horizon(fmus):
    res = _invoke("--step", "0.0003", "--controller", fmus.controller, "--plant", fmus.plant)
    assert res.exit_code == 2
    assert "--step: expected a step that divides the horizon" in res.stderr


def test_compare_cosim_puts_both_laws_side_by_side(tmp_path, paper, fmus, rrd_rows, series):
    from vatc.cosim.runs import compare_cosim

    rrd = tmp_path / "both.rrd"
    report = compare_cosim(
        paper.replace(horizon=0.5), rrd=rrd, spawn=False, connect=None,
        controller=fmus.controller, plant=fmus.plant, progress=False,
    )  # fmt: skip
    assert set(report) == {"variant", "traditional"}
    for metrics in report.values():
        assert metrics["diverged_at"] is None and metrics["iae"] > 0 and metrics["tau_ise"] > 0
    # the traditional law (λ ≡ 0, set into the same FMU) adapts differently
    assert report["variant"]["iae"] != report["traditional"]["iae"]
    rows = rrd_rows(rrd)
    for label in ("variant", "traditional"):
        for path in series:
            assert rows.get(f"/{label}{path}") == 501, (label, path)
    assert not any(p.startswith(("/joint", "/arm")) for p in rows)


def test_traditional_run_has_lambda_zero(paper, fmus):
    from vatc.cosim.master import Master
    from vatc.cosim.runs import traditional
    from vatc.simulation.monolithic import simulate

    sc = traditional(paper.replace(horizon=0.5))
    with Master(sc, fmus.controller, fmus.plant) as master:
        result = master.run(progress=False)
    assert np.all(result.lam == 0.0)
    ref = simulate(sc)
    assert np.max(np.abs(result.theta_hat - ref.theta_hat)) < 0.5
    assert np.max(np.abs(result.q - ref.q)) < 0.05
