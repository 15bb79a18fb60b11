"""The sinks of a recording: a live stream given up is never dropped (the recording owns it)."""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import gc
from vatc.cosim.traces import Recording

class Stalled:  # stands for a rerun stream whose __del__ would wait for the server
    def __del__(self):
        print("dropped", flush=True)

rec = Recording()  # no sink opened
stream = Stalled()
if {abandon}:
    rec.abandon(stream)
    assert rec.abandoned == [stream]
del rec, stream
gc.collect()
print("collected", flush=True)
"""


@pytest.mark.parametrize("abandon", [True, False])
def test_an_abandoned_stream_outlives_its_recording_and_the_interpreter(abandon):
    """Abandoned: neither the garbage collector (once the recording is gone) nor the
    interpreter's teardown drops it. Not abandoned (the control): dropped at once."""
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(abandon=abandon)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout.split()
    assert out == (["collected"] if abandon else ["dropped", "collected"])
