"""``--set KEY=VALUE``: change any key of a scenario's TOML table before it is validated.

KEY is a dotted TOML key (``gains.kp``, ``lambda_schedule.a``, ``plant.parameters.m1``),
VALUE is read as a TOML value (``200``, ``[0.5, -0.5]``, ``"power"``); a value that is not
TOML is kept as the string it is, so ``--set trajectory.kind=setpoint`` works unquoted. An
error in a key an override set names the option and the override, not the file.
"""

from __future__ import annotations

import copy
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from vatc.errors import VatcInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: an override is "KEY=VALUE" (given with --set) or (option, "KEY=VALUE") for options such as
#: --step and --horizon that set one key
Override = str | tuple[str, str]
#: a dotted TOML key (``gains.kp``)
KEY = re.compile(r"[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*")


@dataclass(frozen=True)
class Setting:
    """One parsed override: the option that gave it, its text, the key path and the value."""

    option: str
    text: str
    key: tuple[str, ...]
    value: object

    @property
    def dotted(self) -> str:
        return ".".join(self.key)

    def blames(self, field: str) -> bool:
        """Whether an error in ``field`` comes from this override."""
        field = field.split("[", 1)[0]
        return field == self.dotted or field.startswith(self.dotted + ".")


def parse_override(override: Override) -> Setting:
    """``KEY=VALUE`` read into a :class:`Setting` (errors name the option)."""
    option, text = ("--set", override) if isinstance(override, str) else override
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not KEY.fullmatch(key):
        raise VatcInputError(option, "KEY=VALUE with a dotted TOML key, e.g. gains.kp=200", text)
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # not a TOML value: the string itself (validation says if it fits)
    return Setting(option, text, tuple(key.split(".")), value)


def check_key(key: object, field: str, source: str) -> str:
    """``key`` if it is a dotted TOML key, else a :class:`VatcInputError` naming ``field``."""
    if not isinstance(key, str) or not KEY.fullmatch(key):
        raise VatcInputError(field, "a dotted scenario key such as gains.kp", key, source)
    return key


def settings_of(pairs: Iterable[tuple[str, object]], option: str) -> list[Setting]:
    """(dotted key, value already read) pairs, e.g. a sweep point's, as :class:`Setting`."""
    return [Setting(option, f"{key}={value}", tuple(key.split(".")), value) for key, value in pairs]


def apply_overrides(data: Mapping, settings: Sequence[Setting]) -> dict:
    """A copy of the raw table ``data`` with every setting applied, in order."""
    out = copy.deepcopy(dict(data))
    for setting in settings:
        table = out
        for depth, part in enumerate(setting.key[:-1]):
            inner = table.setdefault(part, {})
            if not isinstance(inner, dict):
                where = ".".join(setting.key[: depth + 1])
                raise VatcInputError(
                    setting.option,
                    f"a key inside a table ({where} is a value, not a table)",
                    setting.text,
                )
            table = inner
        table[setting.key[-1]] = setting.value
    return out


def blame(err: VatcInputError, settings: Iterable[Setting], source: str) -> VatcInputError:
    """``err`` naming the override that set its field, else the file ``source``."""
    for setting in reversed(list(settings)):  # the last override of a key is the one in force
        if setting.blames(err.field):
            # --set names its KEY=VALUE (it may be given many times); --step, --horizon not
            given = f" {setting.text}" if setting.option == "--set" else ""
            return err.with_source(setting.option + given)
    return err.with_source(source)
