"""Every file vatc writes goes through here: atomic, in the mode the umask gives, JSON alike.

A writer fills a temporary file beside the target and renames it into place, so a reader
never sees half a file and an existing file is replaced only by a whole new one. The
temporary file is created with ``mkstemp`` (mode 0600) and given the mode a plain ``open``
would (0666 less the umask) before the rename. :func:`atomic_path` does both for a block;
:func:`temporary_beside` and :func:`commit` are its two halves for writers whose file
outlives one block (a rerun recording, the two FMUs renamed only once both compiled).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TextIO

import numpy as np

from vatc.errors import VatcInputError


def output_folder(option: str, path: str | os.PathLike, *, create: bool = False) -> Path:
    """The folder ``path`` is to be written in; created when ``create``, else it must exist.

    Every option that names an output file checks it with this before any work is done,
    so a bad path is one line (naming ``option``), exit 2, not an error after the run.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if create:
        output_dir(option, folder)
    if not folder.is_dir():
        raise VatcInputError(option, "a path in an existing folder", str(path))
    if target.is_dir():
        raise VatcInputError(option, "a file name, not a folder", str(path))
    return folder


def output_dir(option: str, path: str | os.PathLike) -> Path:
    """The folder ``path`` (an option naming a folder, e.g. --plot, fmu build --out), created
    with its parents if missing; a path that cannot be a folder is one line naming ``option``."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise VatcInputError(
            option, "a folder that can be created", f"{folder}: {err.strerror}"
        ) from None
    return folder


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a new file gets from ``open``: 0666 less the process umask."""
    return 0o666 & ~_umask()


def temporary_beside(path: str | os.PathLike, suffix: str = ".tmp") -> Path:
    """A new, unique, empty temporary file in the folder of ``path`` (which must exist), to
    be filled and then moved onto ``path`` by :func:`commit` (or removed)."""
    target = Path(path)
    folder = output_folder("output", target)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=folder)
    os.close(fd)
    return Path(name)


def commit(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Give ``tmp`` the mode a new file gets (0666 less the umask; ``mkstemp`` made it 0600)
    and rename it onto ``path``, atomically. Returns ``path``."""
    os.chmod(tmp, file_mode())
    os.replace(tmp, path)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it gets the umask's mode and is
    renamed onto ``path``, on an error it is removed and ``path`` is left as it was."""
    tmp = temporary_beside(path, suffix)
    try:
        yield tmp
        commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a temporary text file beside ``path``, then rename it."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as handle:
        write(handle)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` atomically."""
    atomic_write_text(path, lambda handle: handle.write(text))


def jsonable(value: object) -> object:
    """``value`` with numpy types as plain ones, non-finite floats as None, and dataclasses
    as the mapping of their fields (the one JSON form of every record vatc prints)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        x = float(value)
        return x if math.isfinite(x) else None  # JSON has no inf/nan
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


def to_json(data: Mapping) -> str:
    """``data`` as JSON text (indent 2, UTF-8 kept); numpy numbers plain, inf/nan null."""
    return json.dumps(jsonable(data), indent=2, ensure_ascii=False)
