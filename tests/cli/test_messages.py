"""Issue 22: what a user reads. A file whose name starts with '-' (the line says to put it
after --), a cosim that stops at t = 0 (stderr says how many rows the traces hold)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from vatc.scenarios import scenario_text
from vatc.simulation.results import read_csv

VATC = str(Path(sys.executable).parent / "vatc")


def _vatc(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([VATC, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_a_file_named_like_an_option_is_read_after_double_dash(tmp_path):
    (tmp_path / "-dash.toml").write_text(scenario_text("paper")[1], encoding="utf-8")
    refused = _vatc(["scenario", "show", "-dash.toml"], tmp_path)
    assert refused.returncode == 2
    assert refused.stderr == (
        "vatc: error: No such option '-d'. (a file whose name starts with '-' goes after --: "
        "vatc scenario show [OPTIONS] -- -dash.toml)\n"
    )
    shown = _vatc(["scenario", "show", "--", "-dash.toml"], tmp_path)
    assert shown.returncode == 0 and shown.stdout == scenario_text("paper")[1]
    # an option that is no file keeps the plain line
    typo = _vatc(["simulate", "-x"], tmp_path)
    assert typo.stderr == "vatc: error: No such option '-x'. (see vatc simulate --help)\n"


def test_a_cosim_stopped_at_t0_says_what_its_traces_hold(tmp_path):
    """kp = 1e11: the plant's first step fails, the CSV holds the row at t = 0 and stderr
    says so (1 row); kp = 1e12: the controller refuses its first output (|τ| ≥ 1e12), no
    row at all, so no CSV and no summary are written and stderr says so. Exit 1 both."""
    args = ["cosim", "--set", "gains.kp=1e11", "--csv", "run.csv", "--no-progress"]
    proc = _vatc(args, tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("vatc: cosim stopped: plant FMU: fmi2DoStep returned fmi2Discard")
    assert lines[1] == "vatc: the traces up to then were written: 1 row, t = 0 to 0 s"
    data = read_csv(tmp_path / "run.csv")
    assert list(data["time"]) == [0.0]
    assert "wrote run.csv" in proc.stdout
    args = ["cosim", "--set", "gains.kp=1e12", "--csv", "none.csv", "--summary", "s.csv"]
    proc = _vatc(args, tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("vatc: cosim stopped: controller FMU:"), lines
    assert lines[1] == "vatc: the run stopped before its first row: no CSV or summary written"
    assert not (tmp_path / "none.csv").exists() and not (tmp_path / "s.csv").exists()
    assert "wrote" not in proc.stdout


def test_a_run_without_rows_says_no_csv_was_written():
    from vatc.cli.cosim import _traces_line

    assert _traces_line(0, 0.0, None) == (
        "the run stopped before its first row: no CSV or summary written"
    )
    assert _traces_line(0, 0.0, "r.rrd").endswith("; r.rrd holds the run's settings and no rows")
    assert _traces_line(3, 0.002, None).endswith("3 rows, t = 0 to 0.002 s")


def test_a_counter_is_a_line_after_a_quiet_spell_when_not_on_a_terminal(capsys):
    """--progress into a pipe: a branch and bound's live counter is printed as a line once
    nothing was printed for QUIET_FOR seconds (it was never shown: a silent minute)."""
    from vatc.cli.render import Progress

    bar = Progress(True, "vatc verify")
    assert not bar.tty
    bar("cg: 10 boxes, 4 alive, bound 2, attained 1")  # right after the start: not yet
    assert capsys.readouterr().err == ""
    bar.QUIET_FOR = 0.0  # as if the quiet spell had passed
    bar("cg: 20 boxes, 3 alive, bound 1.5, attained 1")
    assert capsys.readouterr().err == "vatc verify: cg: 20 boxes, 3 alive, bound 1.5, attained 1\n"
    Progress(False, "vatc verify")("cg: 30 boxes, 1 alive, bound 1, attained 1")
    assert capsys.readouterr().err == ""  # --no-progress / -q: nothing


def _planar(tmp_path: Path, n: int) -> Path:
    """An n-link planar arm (the paper's with n short links, a set point)."""
    import tomllib

    from vatc.scenarios import to_toml

    data = tomllib.loads(scenario_text("paper")[1])
    data["model"]["links"] = [{"m": 1.0, "l": 0.1, "lc": 0.1}] * n
    data["trajectory"] = {"kind": "setpoint", "q": [0.0] * n}
    data["initial"] = {"q": [0.0] * n, "dq": [0.0] * n, "theta_hat": [7.0]}
    path = tmp_path / f"arm{n}.toml"
    path.write_text(to_toml(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(("progress", "quiet", "lines"), [(True, False, 2), (None, False, 0),
                                                         (True, True, 0)])  # fmt: skip
def test_a_large_arm_is_derived_between_two_stage_lines(tmp_path, capsys, progress, quiet, lines):
    """options.load of a command: the derivation of a large arm (LARGE_ARM joints) is
    announced and timed with the command's --progress/-q (not a terminal: off by default)."""
    import click

    from vatc.cli import options

    path = _planar(tmp_path, options.LARGE_ARM)
    with click.Context(click.Command("verify"), info_name="vatc verify") as ctx:
        ctx.params = {"progress": progress, "quiet": quiet}
        sc = options.load(str(path))
    assert sc.model.n == options.LARGE_ARM
    err = capsys.readouterr().err.splitlines()
    assert len(err) == lines, err
    if lines:
        assert err[0] == (
            f"vatc verify: deriving the symbolic model of {options.LARGE_ARM} joints "
            "(about half a minute for 50)"
        )
        assert err[1].startswith(f"vatc verify: model of {options.LARGE_ARM} joints derived, ")
    with click.Context(click.Command("verify"), info_name="vatc verify") as ctx:
        ctx.params = {"progress": True, "quiet": False}
        options.load(str(_planar(tmp_path, options.LARGE_ARM - 1)))
    assert capsys.readouterr().err == ""  # a smaller arm loads at once: no line
