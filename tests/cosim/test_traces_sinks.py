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


class _Blocked:
    """Stands for rerun's live stream whose native ``set_sinks`` waits for the server."""

    def __init__(self):
        import threading

        self.release = threading.Event()
        self.calls: list[str] = []

    def set_sinks(self, *sinks):
        self.calls.append("set_sinks")
        self.release.wait(60)

    def send_blueprint(self, *_args, **_kwargs):
        self.calls.append("send_blueprint")


def test_a_live_opening_that_blocks_is_abandoned_after_its_time_out(monkeypatch, capsys):
    """set_sinks never returning: one warning line, no live stream, back within the bound."""
    import time
    from types import SimpleNamespace

    from vatc.cosim.traces import Recording, sinks

    monkeypatch.setattr(sinks, "OPEN_TIMEOUT", 0.3)
    stream = _Blocked()
    fake_rr = SimpleNamespace(RecordingStream=lambda *args, **kwargs: stream)
    rec = Recording()
    start = time.monotonic()
    live = rec._open_live(fake_rr, "id", ["sink"], blueprint="layout")
    elapsed = time.monotonic() - start
    try:
        assert live is None
        assert 0.3 <= elapsed < 5.0
        assert rec.abandoned == [stream]
        assert stream.calls == ["set_sinks"]  # the blueprint only after set_sinks returned
        assert capsys.readouterr().err.splitlines() == [
            "vatc cosim: warning: the rerun server did not take the stream's opening "
            "within 0.3 s; not streaming there"
        ]
    finally:
        stream.release.set()


def test_bounded_returns_raises_or_gives_up():
    """_bounded: True once the call returned, its exception re-raised, False while it runs."""
    import threading
    import time

    from vatc.cosim.traces.sinks import _bounded

    done: list[int] = []
    assert _bounded(lambda: done.append(1), 5.0) is True
    assert done == [1]

    def fails():
        raise RuntimeError("flush timed out")

    with pytest.raises(RuntimeError, match="flush timed out"):
        _bounded(fails, 5.0)
    release = threading.Event()
    start = time.monotonic()
    assert _bounded(lambda: release.wait(60), 0.2) is False
    assert time.monotonic() - start < 5.0
    release.set()
