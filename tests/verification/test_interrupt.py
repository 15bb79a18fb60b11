"""SIGINT / SIGTERM stop ``vatc verify`` promptly (exit 130 / 143), no report written."""

from __future__ import annotations

import signal

import pytest
from processes import signal_when_ready


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_verify_stops_on_signal(tmp_path, sig, code):
    report = tmp_path / "r.md"
    run = signal_when_ready(
        # relative angles: the q-box searches, about 12 s of branch and bound
        ["verify", "study-4link", "--set", "model.angles=relative"]
        + ["--progress", "--report", str(report)],
        # ready: the first constant certified, so the next one's branch and bound is running
        lambda stderr: "certified" in stderr,
        sig,
        ready_within=120,
        exit_within=20,
    )
    assert run.code == code, run.stderr
    assert run.waited < 5.0, run.waited
    assert not report.exists()
    assert "Traceback" not in run.stderr
