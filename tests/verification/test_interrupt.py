"""SIGINT / SIGTERM stop ``vatc verify`` promptly (exit 130 / 143), no report written."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import pytest


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_verify_stops_on_signal(tmp_path, sig, code):
    report = tmp_path / "r.md"
    proc = subprocess.Popen(
        # relative angles: the q-box searches, about 12 s of branch and bound
        [sys.executable, "-m", "vatc", "verify", "study-4link", "--set", "model.angles=relative"]
        + ["--progress", "--report", str(report)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: chunks.extend(iter(proc.stderr.read1, b"")))
    reader.start()
    deadline = time.monotonic() + 120
    try:
        # ready: the first constant certified, so the next one's branch and bound is running
        while b"certified" not in b"".join(chunks):
            assert proc.poll() is None, b"".join(chunks).decode()
            assert time.monotonic() < deadline, "no constant certified in 120 s"
            time.sleep(0.01)
        sent = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=20)
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join()
    err = b"".join(chunks).decode(errors="replace")
    assert proc.returncode == code, err
    assert waited < 5.0, waited
    assert not report.exists()
    assert "Traceback" not in err
