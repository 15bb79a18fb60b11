"""Scenarios: everything one run needs, read from a TOML file.

A scenario holds the model, the reference trajectory, the gains kp, kv, α, Γ, the initial
state (q, q̇, θ̂), the λ schedule, the horizon, the communication step, the operating bound γ̄
of A2, and optionally how the true plant differs from the model (``[plant]``). Shipped
scenarios live beside this file (``paper.toml``, ``paper-literal.toml``, ...; ``vatc scenario
list``); the CLI takes a shipped name or a path. See ``vatc scenario show paper``.

One module per job: :mod:`.scenario` (the record), :mod:`.files` (shipped name or path to
TOML text), :mod:`.parse` (validation), :mod:`.overrides` (``--set KEY=VALUE``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from vatc.errors import VatcInputError
from vatc.scenarios.files import DEFAULT, scenario_text, shipped_names
from vatc.scenarios.overrides import Override, Setting, apply_overrides, blame, parse_override
from vatc.scenarios.parse import scenario_from_mapping, scenario_name, validate
from vatc.scenarios.scenario import PlantDeviation, Scenario, step_count
from vatc.scenarios.toml_writer import to_toml
from vatc.validate import MAX_DEPTH

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "DEFAULT",
    "PlantDeviation",
    "Scenario",
    "load_scenario",
    "scenario_from_mapping",
    "scenario_table",
    "to_toml",
    "scenario_text",
    "shipped_names",
    "step_count",
]


def scenario_table(
    name_or_path: str | None = None, overrides: Sequence[Override] = ()
) -> tuple[str, dict, list[Setting]]:
    """(source, raw TOML table with the overrides applied, the parsed overrides): what
    :func:`load_scenario` validates, and what ``vatc scenario show --set`` prints."""
    source, text = scenario_text(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise VatcInputError("toml", "valid TOML", str(err), source) from None
    except RecursionError:  # tomllib recurses per nesting level
        raise VatcInputError(
            "toml", f"tables and arrays nested at most {MAX_DEPTH} deep", None, source
        ) from None
    settings = [parse_override(o) for o in overrides]
    return source, apply_overrides(data, settings), settings


def load_scenario(
    name_or_path: str | None = None, overrides: Sequence[Override] = (), *, derive: bool = True
) -> Scenario:
    """Read and validate a scenario; errors name the file and the key.

    ``overrides``: ``"KEY=VALUE"`` strings (``--set``; dotted TOML key whose parts may index
    an array 1-based, ``model.links[2].m``; value read as TOML)
    applied to the raw table before validation, or ``(option, "KEY=VALUE")`` pairs for an
    option that sets one key (``--step``, ``--horizon``). An error in an overridden key names
    the option. A scenario with overrides is named ``<name>+<KEY=VALUE>...`` unless they set
    ``name``, so that its outputs do not overwrite those of the scenario it came from.
    ``derive=False``: every check but the one that derives the model (P5; :func:`validate`).
    """
    source, changed, settings = scenario_table(name_or_path, overrides)
    if not settings:
        return scenario_from_mapping(changed, source, derive=derive)
    if not any(s.key == ("name",) for s in settings):
        base = scenario_name(changed, source)
        changed["name"] = "+".join([base, *(f"{s.dotted}={_slug(s.value)}" for s in settings)])
    try:
        scenario = validate(changed, source, derive=derive)
    except VatcInputError as err:
        raise blame(err, settings, source) from None
    return scenario.replace(origins=tuple((s.dotted, s.source) for s in settings))


def _slug(value: object) -> str:
    """A value as it may appear in a file name."""
    text = str(value).replace(" ", "")
    return "".join(ch if ch.isalnum() or ch in "._-,[]" else "_" for ch in text)
