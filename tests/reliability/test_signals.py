"""Issue 14.6 / 15.6: SIGINT and SIGTERM during each long phase of simulate, compare,
cosim, verify and fmu build: exit 130 / 143, one line, nothing left in TMPDIR or beside the
targets, no partial output — except cosim's documented partial traces (the rows up to the
signal, written whole).

Each run is signalled when its phase has visibly started (a progress or stage line on
stderr, or the builder's work folder in TMPDIR), so the test does not depend on speed."""

from __future__ import annotations

import signal

import pytest
from hostile import error_lines, leftovers, short_scenario, vatc_env
from processes import signal_when_ready

from vatc.simulation.results import read_csv


def _stderr_has(text: str):
    return lambda stderr, tmpdir: text in stderr


def _tmpdir_has(prefix: str):
    return lambda stderr, tmpdir: any(p.name.startswith(prefix) for p in tmpdir.iterdir())


LONG = 300.0  # s of simulated time: every phase lasts long enough to be signalled

# id: (arguments, when to signal, signal, outputs, partial traces expected)
PHASES = {
    "simulate: integration": (
        # q̇ noise: one CVODES call per held step, so the run lasts long enough to be signalled
        ["simulate", "{long}", "--progress", "--dq-noise", "0.01", "--csv", "out.csv"],
        _stderr_has("t ="),
        signal.SIGINT,
        ["out.csv"],
        False,
    ),
    "compare: integration": (
        ["compare", "{long}", "--progress", "--dq-noise", "0.01", "--plot", "figs"],
        _stderr_has("t ="),
        signal.SIGTERM,
        ["figs"],
        False,
    ),
    "cosim: FMU build": (
        ["cosim", "{long}", "--csv", "out.csv"],
        _tmpdir_has("vatc-fmu-"),
        signal.SIGTERM,
        ["out.csv"],
        False,
    ),
    "cosim: stepping": (
        ["cosim", "{long}", "--progress", "--csv", "out.csv", "--rrd", "out.rrd"],
        _stderr_has(": t ="),
        signal.SIGTERM,
        ["out.csv", "out.rrd"],
        True,
    ),
    "verify: certified constants": (
        ["verify", "{long}", "--progress", "--report", "r.md"],
        _stderr_has("certified"),
        signal.SIGTERM,
        ["r.md"],
        False,
    ),
    "verify: Lyapunov search": (
        ["verify", "{long}", "--progress", "--samples", "2000000", "--report", "r.md"],
        _stderr_has("Lyapunov function"),
        signal.SIGINT,
        ["r.md"],
        False,
    ),
    "verify: invariance run": (
        ["verify", "{long}", "--progress", "--samples", "100", "--report", "r.md"],
        _stderr_has("invariance"),
        signal.SIGTERM,
        ["r.md"],
        False,
    ),
    "fmu build: compiling": (
        ["fmu", "build", "{long}", "--out", "fmus"],
        _tmpdir_has("vatc-fmu-"),
        signal.SIGINT,
        ["fmus/controller.fmu", "fmus/plant.fmu"],
        False,
    ),
}


@pytest.mark.parametrize("phase", list(PHASES))
def test_a_signal_during_a_long_phase(work, phase):
    cwd, tmpdir = work
    args, ready, signum, outputs, partial = PHASES[phase]
    long = short_scenario(cwd, horizon=LONG)
    args = [a.replace("{long}", str(long)) for a in args]
    run = signal_when_ready(
        args, lambda stderr: ready(stderr, tmpdir), signum, cwd=cwd, env=vatc_env(tmpdir)
    )
    code, stderr, stopped_after = run.code, run.stderr, run.waited
    assert code == 128 + signum, stderr[-2000:]
    assert "Traceback" not in stderr and "Aborted" not in stderr, stderr[-2000:]
    assert stopped_after < 30, f"stopped {stopped_after:.1f} s after the signal"
    lines = error_lines(stderr)
    assert sorted(p.name for p in tmpdir.iterdir()) == [], "left in TMPDIR"
    assert leftovers(cwd) == [], "temporary files beside the targets"
    if partial:  # cosim: the traces up to the signal, complete
        data = read_csv(cwd / "out.csv")
        assert 1 < len(data["time"]) < LONG / 1e-3 + 1
        rows = f"{len(data['time'])} rows, t = 0 to {data['time'][-1]:g} s"
        assert f"vatc: the traces up to then were written: {rows}" in lines, lines
        assert (cwd / "out.rrd").stat().st_size > 0
        return
    assert len(lines) == 1 and lines[0].startswith("vatc: interrupted by "), lines
    assert signal.Signals(signum).name in lines[0]
    for name in outputs:
        path = cwd / name
        assert not path.exists() or (path.is_dir() and not any(path.iterdir())), name
