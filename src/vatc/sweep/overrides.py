"""Dotted scenario keys set on the raw TOML table before it is validated.

A sweep axis names a scenario key the way ``--set KEY=VALUE`` does (``gains.kp``,
``trajectory.omega``, ``plant.parameters.m1``), but its values are already TOML values (they
come from the sweep spec), so no text has to be parsed here: :func:`apply` puts each value
into a copy of the table. Errors in a key a setting produced name the setting, not the file.

(``vatc.scenarios.load_scenario(name, overrides=["KEY=VALUE", ...])`` parses the same keys
from the command line; this module is the sweep's value-level half of it.)
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable, Mapping

from vatc.errors import VatcInputError

KEY = re.compile(r"[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*")


def check_key(key: object, field: str, source: str) -> str:
    """``key`` if it is a dotted TOML key, else a :class:`VatcInputError` naming ``field``."""
    if not isinstance(key, str) or not KEY.fullmatch(key):
        raise VatcInputError(field, "a dotted scenario key such as gains.kp", key, source)
    return key


def apply(data: Mapping, settings: Iterable[tuple[str, object]]) -> dict:
    """A deep copy of the raw scenario table ``data`` with each (dotted key, value) set."""
    out = copy.deepcopy(dict(data))
    for key, value in settings:
        parts = key.split(".")
        table = out
        for depth, part in enumerate(parts[:-1]):
            inner = table.setdefault(part, {})
            if not isinstance(inner, dict):
                where = ".".join(parts[: depth + 1])
                raise VatcInputError(key, f"a key inside a table ({where} is a value)", value)
            table = inner
        table[parts[-1]] = copy.deepcopy(value)
    return out
