"""SIGINT / SIGTERM stop ``vatc verify`` promptly (exit 130 / 143), no report written."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_verify_stops_on_signal(tmp_path, sig, code):
    report = tmp_path / "r.md"
    proc = subprocess.Popen(
        # relative angles: the q-box searches, about 12 s of branch and bound
        [sys.executable, "-m", "vatc", "verify", "study-4link", "--set", "model.angles=relative"]
        + ["-q", "--report", str(report)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(4.0)  # imports done, inside the branch and bound
        assert proc.poll() is None, proc.communicate()
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert waited < 5.0, waited
    assert not report.exists()
    assert "Traceback" not in err
