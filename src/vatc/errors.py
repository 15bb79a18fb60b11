"""Errors that reach the user as one line: bad input (exit 2) and signals (exit 130/143).

Every message is one bounded line: an echoed value, a field or a file name is cut to a few
hundred characters (a 500 000-element array or a 5 MiB string is not printed back) and its
control characters are escaped (a newline in a file name does not start a second line).
"""

from __future__ import annotations

import signal

#: at most this many characters of an echoed value (``got``) in a message
MAX_ECHO = 200
#: at most this many characters of a field path or a file name in a message
MAX_NAME = 300


def one_line(text: str, limit: int) -> str:
    """``text`` on one line (control characters escaped) and at most ~``limit`` characters."""
    if len(text) > 4 * limit:  # escape no more than what can be shown
        text = text[: 4 * limit]
        cut = True
    else:
        cut = False
    text = "".join(
        ch if ch.isprintable() or ch == " " else ch.encode("unicode_escape").decode("ascii")
        for ch in text
    )
    if len(text) > limit or cut:
        return f"{text[:limit]}… (cut)"
    return text


def echo(value: object) -> str:
    """The bounded ``repr`` of a value for a message; long sequences are not repr'd whole."""
    if isinstance(value, (list, tuple)) and len(value) > 20:
        head = ", ".join(repr(v)[:40] for v in value[:5])
        return f"[{head}, …] ({len(value)} items)"
    if isinstance(value, str) and len(value) > MAX_ECHO:
        return one_line(repr(value[:MAX_ECHO]), MAX_ECHO) + f" ({len(value)} characters)"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 600:
        return f"an integer of {len(str(abs(value)))} digits"
    return one_line(repr(value), MAX_ECHO)


class VatcInputError(ValueError):
    """Bad input: names where (file), which field, and what was expected.

    The CLI prints ``str(error)`` on one line and exits with code 2.
    """

    def __init__(
        self, field: str, expected: str, got: object = None, source: str | None = None
    ) -> None:
        self.field = field
        self.expected = expected
        self.got = got
        self.source = source
        super().__init__(self._message())

    def _message(self) -> str:
        where = f"{one_line(str(self.source), MAX_NAME)}: " if self.source else ""
        got = "" if self.got is None else f", got {echo(self.got)}"
        field = one_line(str(self.field), MAX_NAME)
        return f"{where}{field}: expected {one_line(str(self.expected), 4 * MAX_NAME)}{got}"

    def with_source(self, source: str) -> VatcInputError:
        """The same error, naming the file it came from."""
        return type(self)(self.field, self.expected, self.got, source)

    def with_prefix(self, prefix: str) -> VatcInputError:
        """The same error with its field path under ``prefix`` (e.g. ``model.links[2]``)."""
        return type(self)(f"{prefix}.{self.field}", self.expected, self.got, self.source)


class VatcOutputError(VatcInputError, OSError):
    """An output that cannot be written: the option, the path and the system's reason.

    ``vatc: error: --csv: cannot write /x/run.csv: No space left on device``; exit 2 like
    other bad input, nothing left behind. An :class:`OSError` too, for callers that catch
    failed writes as such.
    """

    def __init__(self, option: str, path: object, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(option, "a file that can be written", str(path))

    def _message(self) -> str:
        field = one_line(str(self.field), MAX_NAME)
        path = one_line(str(self.path), MAX_NAME)
        return f"{field}: cannot write {path}: {one_line(str(self.reason), MAX_NAME)}"

    def with_source(self, source: str) -> VatcInputError:
        return self  # an output error names its option and path, not a scenario file

    def with_prefix(self, prefix: str) -> VatcInputError:
        return self


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: the run stops, cleans up and exits 128 + the signal number.

    A :class:`KeyboardInterrupt`, so code that keeps its partial results on Ctrl-C (the
    co-simulation's traces) does the same on SIGTERM.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
