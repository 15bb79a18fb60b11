"""Stopping a verification promptly on SIGINT / SIGTERM.

The long stages of ``vatc verify`` are loops of short native calls (a batch of boxes, one
IPOPT solve from one start, one CVODES output interval). Python runs a signal handler only
between such calls, and IPOPT installs its own SIGINT handler for the duration of a solve,
so a Ctrl-C that arrives inside a solve would be lost. :func:`watch` therefore records the
signal in a flag (besides whatever the previous handler does), and every loop calls
:func:`check_interrupt` between its native calls: it raises :class:`Interrupted`, which the
command turns into exit 130 (SIGINT) or 143 (SIGTERM), before any report is written.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

_received: list[int] = []


class Interrupted(Exception):
    """A SIGINT or SIGTERM arrived during the verification."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def check_interrupt() -> None:
    """Raise :class:`Interrupted` if a signal arrived since :func:`watch` started."""
    if _received:
        raise Interrupted(_received[0])


def notify(signum: int) -> None:
    """Record a signal (for handlers installed elsewhere, e.g. by the CLI group)."""
    _received.append(signum)


@contextlib.contextmanager
def watch() -> Iterator[None]:
    """Record SIGINT and SIGTERM while the block runs (main thread only; else a no-op)."""
    _received.clear()
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}

    def handler(signum: int, frame: object) -> None:
        _received.append(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, handler)
    try:
        yield
        check_interrupt()
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        _received.clear()
