"""The second signal exits at once, after the clean-ups registered with interrupts (the
temporary files of vatc.outputs): interrupts.py imports no module above it."""

from __future__ import annotations

import signal
import subprocess
import sys


def test_second_signal_removes_registered_temporaries(tmp_path):
    temporary = tmp_path / "half-written.tmp"
    code = f"""
import signal
from pathlib import Path
from vatc import interrupts, outputs
from vatc.errors import Interrupted

path = Path({str(temporary)!r})
path.write_text("x")
outputs._TEMPORARIES.add(path)
try:
    interrupts._on_signal(signal.SIGTERM, None)  # the first: raised here, unwinding starts
except Interrupted:
    pass
interrupts._on_signal(signal.SIGTERM, None)  # the second: clean up, exit 143 at once
print("not reached")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 128 + signal.SIGTERM, done.stderr[-300:]
    assert "not reached" not in done.stdout
    assert not temporary.exists()
