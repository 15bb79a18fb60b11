"""Errors that reach the user as one line and exit code 2."""

from __future__ import annotations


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
        where = f"{self.source}: " if self.source else ""
        got = "" if self.got is None else f", got {self.got!r}"
        return f"{where}{self.field}: expected {self.expected}{got}"

    def with_source(self, source: str) -> VatcInputError:
        """The same error, naming the file it came from."""
        return VatcInputError(self.field, self.expected, self.got, source)

    def with_prefix(self, prefix: str) -> VatcInputError:
        """The same error with its field path under ``prefix`` (e.g. ``model.links[2]``)."""
        return VatcInputError(f"{prefix}.{self.field}", self.expected, self.got, self.source)
