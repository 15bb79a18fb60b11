"""Where a scenario's (or a sweep spec's) TOML text comes from: a shipped name or a path."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from vatc.errors import VatcInputError
from vatc.validate import file_size

if TYPE_CHECKING:  # (importlib.resources.abc from Python 3.11 on)
    from importlib.abc import Traversable

DEFAULT = "paper"
_FOLDER = resources.files("vatc.scenarios")


def shipped_in(folder: Traversable) -> list[str]:
    """Names of the TOML files shipped in ``folder`` (a folder inside the package)."""
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def shipped_names() -> list[str]:
    """Names of the scenarios shipped inside the package."""
    return shipped_in(_FOLDER)


def toml_text(
    name_or_path: str, folder: Traversable, field: str, kind: str
) -> tuple[str, str, Path | None]:
    """(source label, TOML text, the file's folder or None if shipped) of a name shipped in
    ``folder`` or a path; errors name ``field`` and say what a ``kind`` may be."""
    names = shipped_in(folder)
    if name_or_path in names:
        return name_or_path, folder.joinpath(f"{name_or_path}.toml").read_text(), None
    path = Path(name_or_path)
    if not path.is_file():
        raise VatcInputError(
            field, f"a shipped {kind} ({', '.join(names)}) or the path of a TOML file", name_or_path
        )
    try:
        file_size(path, field)
        return str(path), path.read_text(encoding="utf-8"), path.resolve().parent
    except (OSError, UnicodeDecodeError) as err:
        raise VatcInputError(field, "a readable UTF-8 TOML file", str(err), str(path)) from None


def scenario_text(name_or_path: str | None) -> tuple[str, str]:
    """(source label, TOML text) of a shipped name or a path; ``None`` is the default."""
    source, text, _ = toml_text(name_or_path or DEFAULT, _FOLDER, "scenario", "name")
    return source, text
