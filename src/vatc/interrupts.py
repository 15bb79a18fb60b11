"""SIGINT and SIGTERM: stop promptly, unwind (so every ``finally`` cleans up), exit 130/143.

:func:`handling_signals` installs a handler for both signals around a command. The first
signal raises :class:`~vatc.errors.Interrupted` (a ``KeyboardInterrupt``) in the main thread,
so temporary files, folders and FMU instances are removed by the code that made them, and
outputs that are not complete are never renamed into place. The CLI turns it into one line
and exit code 128 + signal number (130 for SIGINT, 143 for SIGTERM).

CasADi calls Python's signal handlers from inside its numerical routines (CVODES right-hand
sides, IPOPT callbacks) and turns an exception raised there into a ``RuntimeError`` or a
failed solve: IPOPT would swallow Ctrl-C and the run go on, with solver messages on stderr.
So when the signal arrives inside CasADi, the handler only records it and re-arms a short
timer; the exception is raised at the first moment the interpreter is outside CasADi
(vatc's own code between two calls), or at :func:`checkpoint` (called before an output is
renamed into place). A finalizer (a ``__del__``, e.g. Dask's ``Future.__del__`` run by the
garbage collector) is no safe point either: Python prints an exception raised there as
"Exception ignored" and drops it, so the signal is raised in the frame the finalizer
interrupted, as for CasADi. A second signal exits at once (status 128 + signal), after
running the clean-ups registered with :func:`on_hard_exit` (:mod:`vatc.outputs` registers
the removal of its temporary files, :func:`vatc.outputs.remove_temporaries`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from types import FrameType

from vatc.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: s between two attempts to raise a signal that arrived inside CasADi
RETRY = 0.02
_CASADI = f"{os.sep}casadi{os.sep}"

_state: dict[str, int | bool | None] = {"received": None, "raised": False}
#: run on the second signal before the hard exit (registered by modules above this one, so
#: that this module imports none of them)
_HARD_EXIT: list[Callable[[], None]] = []


def on_hard_exit(cleanup: Callable[[], None]) -> None:
    """Run ``cleanup`` (once per registration) when a second signal exits at once."""
    if cleanup not in _HARD_EXIT:
        _HARD_EXIT.append(cleanup)


def received() -> int | None:
    """The signal that arrived during the current command, or None."""
    return _state["received"]


def checkpoint() -> None:
    """Raise :class:`Interrupted` if a signal arrived and was not raised yet (a safe point)."""
    signum = _state["received"]
    if signum is not None and not _state["raised"]:
        _state["raised"] = True
        signal.setitimer(signal.ITIMER_REAL, 0)
        raise Interrupted(int(signum))


def reraise() -> None:
    """Raise :class:`Interrupted` if a signal arrived, even if it was raised once already: for
    a native call (a CasADi ``Function.buffer`` evaluation, called from vatc's own frame) that
    caught the handler's exception and turned it into a failed solve."""
    signum = _state["received"]
    if signum is not None:
        _state["raised"] = True
        signal.setitimer(signal.ITIMER_REAL, 0)
        raise Interrupted(int(signum))


def _inside_casadi(frame: FrameType | None) -> bool:
    return frame is not None and _CASADI in frame.f_code.co_filename


def _safe_frame(frame: FrameType | None) -> FrameType | None:
    """The frame in which raising reaches the command: ``frame`` itself, or the caller of
    the outermost CasADi routine or finalizer on its stack (None: no such caller)."""
    safe, walk = frame, frame
    while walk is not None:
        if _inside_casadi(walk) or walk.f_code.co_name == "__del__":
            safe = walk.f_back
        walk = walk.f_back
    return safe


def _on_signal(signum: int, frame: FrameType | None) -> None:
    if _state["received"] is not None:  # the second signal: no more unwinding
        for cleanup in _HARD_EXIT:
            cleanup()
        os._exit(128 + signum)
    _state["received"] = signum
    _raise_when_safe(frame)


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    if _state["received"] is not None and not _state["raised"]:
        _raise_when_safe(frame)


def _raise_when_safe(frame: FrameType | None) -> None:
    caller = _safe_frame(frame)
    if caller is frame:
        checkpoint()
        return
    # Inside CasADi or a finalizer: raise in the caller outside it, at its next line (a trace
    # hook on that frame only), and retry on a timer in case that frame never gets control back.
    if caller is not None:
        previous = sys.gettrace()

        def at_next_line(traced: FrameType, event: str, arg: object) -> object:
            traced.f_trace = None
            sys.settrace(previous)
            checkpoint()
            return None

        caller.f_trace = at_next_line
        caller.f_trace_lines = True
        if previous is None:
            sys.settrace(_no_new_frames)  # tracing on, so that the caller's hook runs
    signal.setitimer(signal.ITIMER_REAL, RETRY)


def _no_new_frames(frame: FrameType, event: str, arg: object) -> None:
    return None


@contextlib.contextmanager
def handling_signals() -> Iterator[None]:
    """Handle SIGINT and SIGTERM (and the retry timer) while the block runs; restore the
    previous handlers after. Only in the main thread (elsewhere: a no-op)."""
    try:
        previous = {s: signal.signal(s, _on_signal) for s in SIGNALS}
        previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, _on_alarm)
    except ValueError:  # not the main thread
        yield
        return
    _state.update(received=None, raised=False)
    trace = sys.gettrace()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        sys.settrace(trace)
        for s, handler in previous.items():
            signal.signal(s, handler)
