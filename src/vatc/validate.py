"""The one number and vector validator of every input: scenario files, models, the CLI.

Each raises :class:`vatc.errors.VatcInputError` naming the field and what was expected, so a
bad value reads the same wherever it came from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from vatc.errors import VatcInputError


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def number(value: object, field: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a finite float; ``positive``: > 0, ``nonneg``: >= 0."""
    if not _is_number(value):
        raise VatcInputError(field, "a number", value)
    x = float(value)  # type: ignore[arg-type]
    if not math.isfinite(x):
        raise VatcInputError(field, "a finite number", value)
    if positive and x <= 0:
        raise VatcInputError(field, "a positive number", value)
    if nonneg and x < 0:
        raise VatcInputError(field, "a non-negative number", value)
    return x


def vector(
    value: object,
    n: int,
    field: str,
    *,
    positive: bool = False,
    scalar_ok: bool = False,
) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats; ``scalar_ok``: one number stands for all ``n``."""
    if _is_number(value) and (scalar_ok or n == 1):
        value = [value] * n
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        what = f"a number or an array of {n} numbers" if scalar_ok else f"an array of {n} numbers"
        raise VatcInputError(field, what, value)
    out = []
    for x in value:
        if not _is_number(x) or not math.isfinite(x):
            raise VatcInputError(field, f"an array of {n} finite numbers", value)
        if positive and x <= 0:
            raise VatcInputError(field, f"an array of {n} positive numbers", value)
        out.append(float(x))
    return tuple(out)


def integer(value: object, field: str, *, minimum: int | None = None) -> int:
    """``value`` (an int, or its decimal text from the command line) as an int >= minimum."""
    what = "an integer" if minimum is None else f"an integer >= {minimum}"
    if isinstance(value, bool):
        raise VatcInputError(field, what, value)
    try:
        out = int(value) if isinstance(value, (int, str)) else None
    except ValueError:
        out = None
    if out is None or (minimum is not None and out < minimum):
        raise VatcInputError(field, what, value)
    return out
