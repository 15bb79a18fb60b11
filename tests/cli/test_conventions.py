"""One convention per idea across the commands: ``--set``, ``--step``/``--horizon``, progress,
the JSON shape, output folders and modes, scenario names, effort metrics, ``scenario list``.

The runs are short (0.2 s of the paper scenario, or ``--horizon`` on a shipped one).
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.scenarios import load_scenario, scenario_text, shipped_names
from vatc.simulation.results import read_csv


def run(*args: object):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_error_line(result) -> str:
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


@contextlib.contextmanager
def umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def short(tmp_path) -> Path:
    """paper.toml saved as short.toml: the scenario "short", 0.2 s long (--set horizon)."""
    path = tmp_path / "short.toml"
    path.write_text(scenario_text("paper")[1].replace("horizon = 10.0", "horizon = 0.2"))
    return path


# -- names: a scenario from a file is named after the file ----------------------------------


def test_a_copy_of_a_shipped_scenario_is_named_after_its_file(tmp_path):
    pytest.importorskip("matplotlib")
    mine = tmp_path / "my.toml"
    mine.write_text(run("scenario", "show", "paper").stdout)
    result = run("compare", mine, "--horizon", "0.1", "--plot", tmp_path / "p2")
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in (tmp_path / "p2").iterdir())
    # named after the file, with the override in the name: nothing called paper-* is written
    assert names == [
        "my+horizon=0.1-fig2-tracking-error.png",
        "my+horizon=0.1-fig3-parameter-estimate.png",
    ]
    assert "scenario my+horizon=0.1," in result.stdout


@pytest.mark.parametrize("how", ["file name", "name key"])
def test_a_file_cannot_take_a_shipped_scenarios_name(tmp_path, how):
    text = scenario_text("paper")[1]
    if how == "file name":
        path = tmp_path / "paper.toml"
        path.write_text(text)
    else:
        path = tmp_path / "other.toml"
        path.write_text('name = "paper-literal"\n' + text)
    line = one_error_line(run("simulate", path))
    assert line.startswith(f"vatc: error: {path}: name: expected a name no shipped scenario has")


def test_a_file_may_name_itself(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text('name = "stiff-arm"\n' + scenario_text("paper")[1])
    assert load_scenario(str(path)).name == "stiff-arm"


# -- --set KEY=VALUE ----------------------------------------------------------------------------


def test_set_changes_the_raw_table_before_validation():
    sc = load_scenario(
        "paper",
        [
            "gains.kp=200",
            "initial.q=[0.5, -0.5]",
            'lambda_schedule={ kind = "power", a = 3, p = 2 }',  # a whole table
            "plant.parameters.m1=1.1",
        ],
    )
    bare = load_scenario("paper", ["lambda_schedule.kind=exponential"])  # not TOML: a string
    assert bare.lambda_schedule == load_scenario("paper").lambda_schedule
    assert sc.kp == 200.0 and sc.kv == 100.0
    assert sc.q0 == (0.5, -0.5)
    assert sc.lambda_schedule.kind == "power" and sc.lambda_schedule.coefficients() == (3, 0, 2)
    assert sc.plant.parameters == {"m1": 1.1}
    assert sc.name.startswith("paper+gains.kp=200+")  # its outputs are not paper's
    assert load_scenario("paper", ["name=mine", "gains.kp=200"]).name == "mine"
    assert load_scenario("paper").kp == 100.0  # the shipped table itself is not changed


def test_set_on_the_command_line_changes_the_run(short):
    plain = json.loads(run("simulate", short, "--json").stdout)
    stiff = json.loads(run("simulate", short, "--set", "gains.kp=400", "--json").stdout)
    assert stiff["scenario"] == "short+gains.kp=400"
    iae = [d["runs"]["scenario"]["metrics"]["iae"] for d in (plain, stiff)]
    assert iae[1] < iae[0]  # a stiffer kp tracks better over the transient


@pytest.mark.parametrize(
    "setting, field, expected",
    [
        ("gains.kp=abc", "gains.kp", "a positive finite number"),
        ("gains.kp=-5", "gains.kp", "a positive number"),
        ("gains.kq=1", "gains.kq", "one of alpha, gamma, kp, kv"),
        ("initial.q=[1]", "initial.q", "an array of 2 finite numbers"),
        ("model.links=3", "model.links", "a non-empty array of link tables"),
    ],
)
def test_a_bad_set_names_the_option(short, setting, field, expected):
    line = one_error_line(run("simulate", short, "--set", setting))
    assert line.startswith(f"vatc: error: --set {setting}: {field}: expected {expected}"), line


@pytest.mark.parametrize("setting", ["gains.kp", "=3", "gains..kp=1", "gains.kp.x=1"])
def test_a_malformed_set_names_the_option(short, setting):
    line = one_error_line(run("simulate", short, "--set", setting))
    assert line.startswith("vatc: error: --set"), line


@pytest.mark.parametrize(
    "command", [["verify"], ["fmu", "variables"], ["model", "check"], ["model", "show"]]
)
def test_every_command_with_a_scenario_takes_set(command):
    line = one_error_line(run(*command, "paper", "--set", "gains.kv=-1"))
    assert line.startswith("vatc: error: --set gains.kv=-1: gains.kv: expected"), line


# -- --step, --horizon ------------------------------------------------------------------------


def test_step_and_horizon(short, tmp_path):
    csv = tmp_path / "run.csv"
    result = run("simulate", short, "--horizon", "0.1", "--step", "0.002", "--csv", csv)
    assert result.exit_code == 0, result.output
    time = read_csv(csv)["time"]
    assert len(time) == 51 and time[-1] == pytest.approx(0.1)
    line = one_error_line(run("simulate", short, "--step", "0.0003"))
    assert line.startswith("vatc: error: --step: step: expected a step that divides the horizon")
    line = one_error_line(run("compare", short, "--horizon", "-1"))
    assert line.startswith("vatc: error: --horizon: horizon: expected a positive number")


@pytest.mark.parametrize("command", ["simulate", "compare", "cosim", "verify"])
def test_run_commands_share_the_options(command):
    result = run(command, "--help")
    for option in ("--set", "--step", "--horizon", "--progress / --no-progress", "-q, --quiet"):
        assert option in result.stdout, (command, option)


# -- progress -------------------------------------------------------------------------------


def test_progress_and_quiet(short):
    shown = run("simulate", short, "--progress")
    assert shown.exit_code == 0 and "t =" in shown.stderr and "100%" in shown.stderr
    assert run("simulate", short, "--progress", "-q").stderr == ""
    assert run("simulate", short).stderr == ""  # not a terminal: no progress by default


def test_fmu_build_stage_lines_and_quiet(short, tmp_path):
    shown = run("fmu", "build", short, "--fmi", "2", "--out", tmp_path / "a", "--progress")
    assert shown.exit_code == 0, shown.output
    lines = shown.stderr.strip().splitlines()
    assert [line.split(":")[1].strip() for line in lines] == [
        "controller (FMI 2.0)",
        "plant (FMI 2.0)",
    ]
    assert all("C generated and compiled" in line for line in lines)
    quiet = run("fmu", "build", short, "--fmi", "2", "--out", tmp_path / "b", "--progress", "-q")
    assert quiet.exit_code == 0 and quiet.stderr == ""


# -- output folders and file modes --------------------------------------------------------------


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o027, 0o640)])
def test_outputs_get_the_mode_the_umask_gives(tmp_path, short, mask, expected):
    pytest.importorskip("matplotlib")
    out = tmp_path / "new" / "folder"  # missing: every output option creates its folder
    with umask(mask):
        sim = run("simulate", short, "--csv", out / "run.csv")
        cmp = run("compare", short, "--plot", out / "figs")
        fmu = run("fmu", "build", short, "--out", out / "fmus")
    for result in (sim, cmp, fmu):
        assert result.exit_code == 0, result.output
    files = [out / "run.csv", *sorted((out / "figs").glob("*.png"))]
    files += [out / "fmus" / "controller.fmu", out / "fmus" / "plant.fmu"]
    assert len(files) == 5
    for path in files:
        assert mode(path) == expected, (path, oct(mode(path)))
    assert not [p for p in out.rglob(".*") if p.is_file()]  # no temporary file left


def test_write_text_and_atomic_path_modes(tmp_path):
    from vatc.outputs import atomic_path, write_text

    with umask(0o077):
        write_text(tmp_path / "a.txt", "x")
        with atomic_path(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"y")
    assert mode(tmp_path / "a.txt") == 0o600 and mode(tmp_path / "b.bin") == 0o600
    with umask(0o002):
        write_text(tmp_path / "a.txt", "z")  # a replaced file gets the new mode
    assert mode(tmp_path / "a.txt") == 0o664 and (tmp_path / "a.txt").read_text() == "z"


def test_an_output_folder_that_cannot_be_created(tmp_path, short):
    (tmp_path / "file").write_text("")
    line = one_error_line(run("simulate", short, "--csv", tmp_path / "file" / "x" / "run.csv"))
    assert line.startswith("vatc: error: --csv: expected a folder that can be created")


# -- bad options blame themselves -------------------------------------------------------------


def test_sigma_blames_sigma(short):
    line = one_error_line(run("simulate", short, "--sigma", "-1"))
    assert line == "vatc: error: --sigma: expected a non-negative number, got -1.0"
    line = one_error_line(run("compare", short, "--sigma", "nan"))
    assert line.startswith("vatc: error: --sigma: expected a finite number")


# -- JSON shape and effort metrics ------------------------------------------------------------


def test_effort_metrics_match_an_independent_computation_from_the_csv(short, tmp_path):
    csv = tmp_path / "run.csv"
    data = json.loads(run("simulate", short, "--csv", csv, "--json").stdout)
    head = ["scenario", "source", "horizon", "step", "gamma_bar", "csv", "summary", "runs"]
    assert list(data) == head
    metrics = data["runs"]["scenario"]["metrics"]
    cols = read_csv(csv)
    t = cols["time"]
    tau = np.column_stack([cols["tau[1]"], cols["tau[2]"]])
    assert metrics["max_abs_tau"] == [max(abs(x) for x in tau[:, i]) for i in range(2)]
    # ∫‖τ‖²dt by Simpson's rule on the 1 ms grid (200 intervals): it agrees with the
    # trapezoid of the metrics to the grid's accuracy, not to the last digit
    square = (tau**2).sum(axis=1)
    h = t[1] - t[0]
    simpson = h / 3 * (square[0] + square[-1] + 4 * square[1:-1:2].sum() + 2 * square[2:-1:2].sum())
    assert metrics["tau_ise"] == pytest.approx(simpson, rel=1e-3)
    assert metrics["rms_tau"] == pytest.approx(np.sqrt(simpson / 0.2), rel=1e-3)
    # the paper's initial error: max ‖q̃‖ is ‖q̃(0)‖, and the table says so
    e0 = np.hypot(cols["e[1]"][0], cols["e[2]"][0])
    assert metrics["initial_error"] == pytest.approx(e0) == metrics["max_error"]
    text = run("simulate", short).stdout
    for row in ("max |τ1| [N·m]", "max |τ2| [N·m]", "RMS ‖τ‖ [N·m]", "∫‖τ‖²dt", "q̃(0)"):
        assert row in text, row


def test_compare_has_the_shape_of_simulate(short):
    data = json.loads(run("compare", short, "--json").stdout)
    assert data["scenario"] == "short" and list(data["runs"]) == ["variant", "traditional"]
    for law in data["runs"].values():
        assert list(law) == ["law", "metrics", "max_speed", "diverged_at", "divergence_reason"]
        assert {"iae", "max_abs_tau", "rms_tau", "tau_ise", "tail_max_error"} <= set(law["metrics"])


def test_summary_csv_is_the_json_metrics(short, tmp_path):
    import csv

    path = tmp_path / "out" / "summary.csv"
    data = json.loads(run("compare", short, "--summary", path, "--json").stdout)
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["label"] for r in rows] == ["variant", "traditional"]
    for row in rows:
        metrics = data["runs"][row["label"]]["metrics"]
        assert float(row["iae"]) == metrics["iae"] and float(row["tau_ise"]) == metrics["tau_ise"]
        assert float(row["max_abs_tau[2]"]) == metrics["max_abs_tau"][1]
        if metrics["settling_time"] is None:
            assert row["settling_time"] == ""  # never settled: an empty cell
    assert "wrote" in run("simulate", short, "--summary", path).stdout


# -- scenario list --------------------------------------------------------------------------------


def test_scenario_list_json():
    data = json.loads(run("scenario", "list", "--json").stdout)
    names = [s["name"] for s in data["scenarios"]]
    assert names == shipped_names() and "paper" in names
    paper = data["scenarios"][names.index("paper")]
    assert paper["unknown"] == ["m2"] and paper["links"] == 2 and paper["horizon"] == 10.0
    text = run("scenario", "list").stdout
    assert all(name in text for name in names)


# -- scenario show --set --------------------------------------------------------------------------


@pytest.mark.parametrize("name", shipped_names())
def test_to_toml_reads_back_to_the_same_table(name):
    from vatc.scenarios import to_toml

    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    data = tomllib.loads(scenario_text(name)[1])
    assert tomllib.loads(to_toml(data)) == data


def test_scenario_show_with_set_prints_the_changed_scenario(tmp_path):
    result = run("scenario", "show", "study-disturbance", "--set", "gains.kp=250")
    assert result.exit_code == 0, result.output
    path = tmp_path / "stiffer.toml"
    path.write_text(result.stdout)
    saved = load_scenario(str(path))
    assert saved.name == "stiffer"  # no name copied: named after the file it is saved as
    expected = load_scenario("study-disturbance", ["gains.kp=250"])
    assert saved.replace(name=expected.name, source=expected.source) == expected
    line = one_error_line(run("scenario", "show", "paper", "--set", "gains.kp=-1"))
    assert line.startswith("vatc: error: --set gains.kp=-1: gains.kp: expected")
