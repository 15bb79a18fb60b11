"""``--set KEY=VALUE``: change any key of a scenario's TOML table before it is validated.

KEY is a dotted TOML key (``gains.kp``, ``lambda_schedule.a``, ``plant.parameters.m1``) whose
parts may index an array with ``[i]``, **1-based** as the links are numbered (m1, l2; link 1
is ``model.links[1]``): ``model.links[2].m`` is the mass of link 2, ``initial.q[1]`` the
first entry of q(0). VALUE is read as a TOML value (``200``, ``[0.5, -0.5]``, ``"power"``); a
value that is not TOML is kept as the string it is, so ``--set trajectory.kind=setpoint``
works unquoted. An index changes one element of an array that is there (it neither appends
nor creates one); setting the whole array (``initial.q=[0.1, 0.2]``) works as before. An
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
_NAME = r"[A-Za-z0-9_-]+"
_PART = rf"{_NAME}(?:\[[^\[\]]*\])*"
#: a dotted TOML key whose parts may carry [i] indices (``gains.kp``, ``model.links[2].m``)
KEY = re.compile(rf"{_PART}(?:\.{_PART})*")
_TOKEN = re.compile(rf"\.?({_NAME})|\[([^\[\]]*)\]")
_INDEX = re.compile(r"[0-9]{1,9}")
#: a key's path: table keys (str) and 1-based array indices (int)
Path = tuple[str | int, ...]
_WHOLE = "an integer index (1-based: the first is [1])"
KEY_EXAMPLE = "a dotted scenario key such as gains.kp or model.links[2].m (indices from 1)"


def dotted(parts: Path) -> str:
    """The text of a path: ``("model", "links", 2, "m")`` is ``model.links[2].m``."""
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts).lstrip(".")


def key_parts(key: str, source: str | None = None) -> Path:
    """The path of a key that matches :data:`KEY`; an index that is not a whole number is a
    :class:`VatcInputError` naming the key up to it (and ``source``)."""
    parts: list[str | int] = []
    for match in _TOKEN.finditer(key):
        name, index = match.groups()
        if name is not None:
            parts.append(name)
            continue
        if not _INDEX.fullmatch(index):
            where = f"{dotted(tuple(parts))}[{index}]"
            raise VatcInputError(where, _WHOLE, index, source)
        parts.append(int(index))
    return tuple(parts)


def _field_parts(field: str) -> Path | None:
    """The path of an error's field (``model.links[2].m``), or None if it is not a key."""
    if not KEY.fullmatch(field):
        return None
    try:
        return key_parts(field)
    except VatcInputError:
        return None


def covers(key: Path, field: str) -> bool:
    """Whether an error in ``field`` comes from setting ``key``: the field is the key or lies
    inside it (``model.links`` covers ``model.links[2].m``), or is an array one of whose
    elements the key set (``initial.q[1]`` covers ``initial.q``)."""
    path = _field_parts(field)
    if path is None:
        return False
    n = len(path)
    return path[: len(key)] == key or (key[:n] == path and n < len(key) and isinstance(key[n], int))


@dataclass(frozen=True)
class Setting:
    """One parsed override: the option that gave it, its text, the key path and the value."""

    option: str
    text: str
    key: Path
    value: object

    @property
    def dotted(self) -> str:
        return dotted(self.key)

    @property
    def source(self) -> str:
        """What an error it causes names: ``--set KEY=VALUE`` (it may be given many times), or
        the option alone (``--step``, ``--horizon``)."""
        return f"{self.option} {self.text}" if self.option == "--set" else self.option

    def blames(self, field: str) -> bool:
        """Whether an error in ``field`` comes from this override (:func:`covers`)."""
        return covers(self.key, field)


def parse_override(override: Override) -> Setting:
    """``KEY=VALUE`` read into a :class:`Setting` (errors name the option)."""
    option, text = ("--set", override) if isinstance(override, str) else override
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not KEY.fullmatch(key):
        raise VatcInputError(
            option, "KEY=VALUE with a dotted key, e.g. gains.kp=200 or model.links[2].m=12", text
        )
    parts = key_parts(key, f"{option} {text}")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # not a TOML value: the string itself (validation says if it fits)
    return Setting(option, text, parts, value)


def check_key(key: object, field: str, source: str) -> str:
    """``key`` in its canonical text if it is a scenario key (:data:`KEY`), else a
    :class:`VatcInputError` naming ``field``."""
    if not isinstance(key, str) or not KEY.fullmatch(key):
        raise VatcInputError(field, KEY_EXAMPLE, key, source)
    try:
        return dotted(key_parts(key))
    except VatcInputError as err:
        raise VatcInputError(field, f"{err.field}: {err.expected}", err.got, source) from None


def settings_of(pairs: Iterable[tuple[str, object]], option: str) -> list[Setting]:
    """(key, value already read) pairs, e.g. a sweep point's, as :class:`Setting`."""
    return [Setting(option, f"{key}={value}", key_parts(key), value) for key, value in pairs]


def _child(node: object, part: str | int, path: Path, source: str, create: bool) -> object:
    """``node[part]`` for the key ``path + (part,)``: a table's key (a missing one is a new
    table if ``create``, else None) or an array's element ``part`` (1-based)."""
    where = dotted(path)
    if isinstance(part, int):
        if not isinstance(node, list):
            table = isinstance(node, Mapping)
            why = " (it is a table)" if table else " (the key is not set)" if node is None else ""
            raise VatcInputError(where, f"an array to index{why}", None if table else node, source)
        if not 1 <= part <= len(node):
            first = " (indices start at 1)" if part == 0 else ""
            raise VatcInputError(
                f"{where}[{part}]", f"an index in 1..{len(node)}{first}", part, source
            )
        return node[part - 1]
    if isinstance(node, list):
        raise VatcInputError(
            where, f"an index such as {where}[1] (an array of {len(node)})", part, source
        )
    if not isinstance(node, dict):
        raise VatcInputError(where, f"a table to hold the key {part!r}", node, source)
    if create and part not in node:
        node[part] = {}
    return node.get(part)


def lookup(table: Mapping, key: str) -> object:
    """The value at ``key`` in ``table`` (indices 1-based), or None where the key is not set."""
    node: object = table
    path = key_parts(key)
    for depth, part in enumerate(path):
        try:
            node = _child(node, part, path[:depth], "", create=False)
        except VatcInputError:
            return None
        if node is None:
            return None
    return node


def apply_overrides(data: Mapping, settings: Sequence[Setting]) -> dict:
    """A copy of the raw table ``data`` with every setting applied, in order. An index out of
    the array's range, into a value that is no array, or a table key on an array is a
    :class:`VatcInputError` naming the setting's source and the key up to the fault."""
    out = copy.deepcopy(dict(data))
    for setting in settings:
        node: object = out
        path = setting.key
        for depth, part in enumerate(path[:-1]):  # a missing table on the way is created
            create = isinstance(path[depth + 1], str)
            node = _child(node, part, path[:depth], setting.source, create=create)
        last = path[-1]
        _child(node, last, path[:-1], setting.source, create=False)  # checks the place
        node[last if isinstance(last, str) else last - 1] = setting.value  # type: ignore[index]
    return out


def blame(err: VatcInputError, settings: Iterable[Setting], source: str) -> VatcInputError:
    """``err`` naming the override that set its field, else the file ``source``."""
    for setting in reversed(list(settings)):  # the last override of a key is the one in force
        if setting.blames(err.field):
            return err.with_source(setting.source)
    return err.with_source(source)
