"""``vatc`` as a process that is signalled once it is ready, its exit timed (the signal tests
of tests/verification and tests/reliability)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Signalled:
    """How a signalled ``vatc`` ended."""

    code: int  # its exit code
    stderr: str  # everything it wrote on stderr
    waited: float  # s from the signal to its exit


def signal_when_ready(
    args: Sequence[str],
    ready: Callable[[str], bool],
    signum: int,
    *,
    ready_within: float = 120.0,
    exit_within: float = 60.0,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
) -> Signalled:
    """Run ``python -m vatc ARGS``, send ``signum`` once ``ready(stderr so far)`` holds, wait
    for the exit. The readiness is what the run shows (a progress or stage line, a file), so
    no test depends on the machine's speed.

    An AssertionError (with the tail of stderr) if vatc exits before it is ready, is not
    ready within ``ready_within`` s, or still runs ``exit_within`` s after the signal; the
    process is killed then, never left behind."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "vatc", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    pipe = proc.stderr
    assert pipe is not None
    chunks: list[bytes] = []
    # read in a thread: a full pipe would block vatc, and a read here would block the wait
    reader = threading.Thread(target=lambda: chunks.extend(iter(pipe.read1, b"")))
    reader.start()

    def stderr() -> str:
        return b"".join(chunks).decode(errors="replace")

    def failed(why: str) -> AssertionError:
        return AssertionError(f"vatc {why}: {stderr()[-2000:]}")

    deadline = time.monotonic() + ready_within
    try:
        while not ready(stderr()):
            if proc.poll() is not None:
                raise failed(f"exited ({proc.returncode}) before it was ready")
            if time.monotonic() > deadline:
                raise failed(f"not ready within {ready_within:g} s")
            time.sleep(0.01)
        proc.send_signal(signum)
        sent = time.monotonic()
        try:
            code = proc.wait(timeout=exit_within)
        except subprocess.TimeoutExpired:
            name = signal.Signals(signum).name
            raise failed(f"still runs {exit_within:g} s after {name}") from None
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)  # a grandchild (a Dask worker) may hold stderr open a while
    return Signalled(code, stderr(), waited)
