"""The checks of every number and size a scenario (file or ``--set``) or an option gives.

One place for what a number must be, so that the scenario loader, the model description,
the λ schedule, the trajectory and the CLI refuse the same values with the same words:

- a real number (not a bool, not a string), finite, not an integer too large for a float
  (a 400-digit TOML integer is refused here, not as ``OverflowError`` later);
- of magnitude at most :data:`MAX_MAGNITUDE` and, unless zero, at least
  :data:`MIN_MAGNITUDE`, so that the products and ratios the model forms (m·lc², A·ω²,
  horizon/step) stay finite floats;
- arrays: the length is checked before any element, and data nests at most
  :data:`MAX_DEPTH` tables/arrays deep.

Every failure is a :class:`~vatc.errors.VatcInputError` naming the field.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

from vatc.errors import VatcInputError

#: largest magnitude of a scenario number: squares and products of two stay finite
MAX_MAGNITUDE = 1e100
#: smallest magnitude of a non-zero scenario number (ratios such as horizon/step stay finite)
MIN_MAGNITUDE = 1e-100
#: deepest nesting of tables and arrays in scenario data (a scenario needs 3)
MAX_DEPTH = 16
#: largest input file read whole (a scenario is a few KiB; 500 000 numbers are ~3 MiB)
MAX_FILE_BYTES = 64 * 2**20


def _kind(positive: bool, nonneg: bool) -> str:
    return "a positive" if positive else "a non-negative" if nonneg else "a"


def number(value: object, field: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """``value`` as a float, or :class:`VatcInputError` naming ``field``.

    ``positive``: > 0; ``nonneg``: >= 0. Refused: bools, non-numbers, integers beyond float
    range, nan/inf, magnitudes beyond [:data:`MIN_MAGNITUDE`, :data:`MAX_MAGNITUDE`] (0 is
    allowed unless ``positive``).
    """
    what = f"{_kind(positive, nonneg)} finite number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise VatcInputError(field, what, value)
    try:
        x = float(value)
    except OverflowError:  # an int too large for a float
        raise VatcInputError(field, f"{what} (within ±{MAX_MAGNITUDE:g})", value) from None
    if not math.isfinite(x):
        raise VatcInputError(field, what, value)
    if x != 0 and not MIN_MAGNITUDE <= abs(x) <= MAX_MAGNITUDE:
        raise VatcInputError(
            field, f"{what} of magnitude {MIN_MAGNITUDE:g} to {MAX_MAGNITUDE:g} (or 0)", value
        )
    if positive and x <= 0:
        raise VatcInputError(field, "a positive number", value)
    if nonneg and x < 0:
        raise VatcInputError(field, "a non-negative number", value)
    return x


def numbers(
    value: object,
    field: str,
    size: int,
    *,
    positive: bool = False,
    nonneg: bool = False,
    scalar_ok: bool = False,
) -> tuple[float, ...]:
    """An array of exactly ``size`` numbers (each as :func:`number`); a scalar stands for a
    one-element array, or for ``size`` equal elements when ``scalar_ok``."""
    adjective = "positive " if positive else "non-negative " if nonneg else ""
    what = f"an array of {size} {adjective}finite numbers"
    if scalar_ok:
        what = f"a number or {what}"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if size == 1 or scalar_ok:
            value = [value] * size
    if not isinstance(value, Sequence) or isinstance(value, (str, bytes)) or len(value) != size:
        raise VatcInputError(field, what, value)  # a long array is echoed as its length
    out = []
    for i, x in enumerate(value, start=1):
        try:
            out.append(number(x, field, positive=positive, nonneg=nonneg))
        except VatcInputError as err:
            raise VatcInputError(field, f"{what} (item {i}: {err.expected})", x) from None
    return tuple(out)


def integer(value: object, field: str, *, low: int = 0, high: int = 2**63 - 1) -> int:
    """``value`` as an int in [low, high] (seeds, counts: what a C or numpy call accepts);
    the decimal text of one (ASCII digits, from the command line) is read as that int."""
    what = f"an integer from {low} to {high}"
    if isinstance(value, str):
        text = value.strip()
        digits = text[1:] if text[:1] in "+-" else text
        if digits.isascii() and digits.isdigit() and len(digits) <= 19:
            value = int(text)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise VatcInputError(field, what, value)
    return value


def too_deep(data: object) -> str | None:
    """The path (``model.links[1]``) of the first place where ``data`` nests mappings and
    sequences deeper than :data:`MAX_DEPTH`, or None. Iterative, so a hostile nesting
    cannot exhaust the stack."""
    stack: list[tuple[object, tuple]] = [(data, ())]
    while stack:
        item, path = stack.pop()
        if isinstance(item, Mapping):
            children = [(v, (*path, str(k))) for k, v in item.items()]
        elif isinstance(item, Sequence) and not isinstance(item, (str, bytes)):
            children = [(v, (*path, f"[{i}]")) for i, v in enumerate(item, start=1)]
        else:
            continue
        if len(path) >= MAX_DEPTH:
            return ".".join(path[:3]).replace(".[", "[") or "scenario"
        stack.extend(children)
    return None


def shallow(data: object, field: str = "scenario") -> None:
    """Refuse data nested deeper than :data:`MAX_DEPTH` (a scenario needs 3 levels), naming
    the key where it happens."""
    where = too_deep(data)
    if where is not None:
        raise VatcInputError(
            where if where != "scenario" else field,
            f"tables and arrays nested at most {MAX_DEPTH} deep",
            "deeper nesting",
        )


def file_size(path: os.PathLike | str, field: str) -> None:
    """Refuse a file larger than :data:`MAX_FILE_BYTES` before reading it whole."""
    size = os.stat(path).st_size
    if size > MAX_FILE_BYTES:
        raise VatcInputError(
            field, f"a file of at most {MAX_FILE_BYTES // 2**20} MiB", f"{path}: {size} bytes"
        )


def index_name(text: str) -> int | None:
    """The link number of a parameter name's suffix (``"12"`` in ``m12``): ASCII digits only
    (a unicode digit such as ``²`` is no index), else None."""
    if text.isascii() and text.isdigit() and len(text) <= 6:
        return int(text)
    return None
