"""Where a scenario's TOML text comes from: a shipped name or a path."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from vatc.errors import VatcInputError
from vatc.validate import file_size

DEFAULT = "paper"
_PACKAGE = "vatc.scenarios"


def shipped_names() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    return sorted(
        p.name[: -len(".toml")]
        for p in resources.files(_PACKAGE).iterdir()
        if p.name.endswith(".toml")
    )


def scenario_text(name_or_path: str | None) -> tuple[str, str]:
    """(source label, TOML text) of a shipped name or a path; ``None`` is the default."""
    name_or_path = name_or_path or DEFAULT
    if name_or_path in shipped_names():
        return name_or_path, resources.files(_PACKAGE).joinpath(f"{name_or_path}.toml").read_text()
    path = Path(name_or_path)
    if not path.is_file():
        raise VatcInputError(
            "scenario",
            f"a shipped name ({', '.join(shipped_names())}) or the path of a TOML file",
            name_or_path,
        )
    try:
        file_size(path, "scenario")
        return str(path), path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise VatcInputError(
            "scenario", "a readable UTF-8 TOML file", str(err), str(path)
        ) from None
