"""The signal handling of vatc.interrupts in-process: a signal that arrives inside CasADi
(a frame of a file under .../casadi/) is not raised there — CasADi would swallow it — but
at the next line of the caller's own code; elsewhere it is raised at once."""

from __future__ import annotations

import os
import signal

import pytest

from vatc.errors import Interrupted
from vatc.interrupts import handling_signals, received

FAKE_CASADI = f"{os.sep}site{os.sep}casadi{os.sep}casadi.py"
SOURCE = """
def work(n):
    os.kill(os.getpid(), signal.SIGTERM)
    total = 0
    for i in range(n):
        total += i
    state["done"] = total
    return total
"""


def _fake_casadi() -> dict:
    namespace = {"os": os, "signal": signal, "state": {}}
    exec(compile(SOURCE, FAKE_CASADI, "exec"), namespace)
    return namespace


def test_a_signal_inside_casadi_is_raised_at_the_callers_next_line():
    fake = _fake_casadi()
    reached = []
    with handling_signals():
        with pytest.raises(Interrupted) as err:
            fake["work"](100_000)  # the signal arrives in here
            reached.append("the next line")  # raised before this line runs
    assert fake["state"]["done"] == sum(range(100_000)), "CasADi's call was cut short"
    assert reached == []
    assert err.value.signum == signal.SIGTERM and err.value.exit_code == 143
    assert received() == signal.SIGTERM


def test_a_signal_in_our_own_code_is_raised_at_once():
    reached = []
    with handling_signals():
        with pytest.raises(Interrupted) as err:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                reached.append(1)
    assert len(reached) < 1000
    assert err.value.exit_code == 130


def test_the_previous_handlers_come_back():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)}
    with handling_signals():
        assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in before} == before
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
