"""Every file vatc writes goes through here: atomic, in the mode the umask gives, JSON alike.

A writer fills a temporary file beside the target and renames it into place, so a reader
never sees half a file and an existing file is replaced only by a whole new one. The
temporary file is created with ``mkstemp`` (mode 0600) and given the mode a plain ``open``
would (0666 less the umask) before the rename. :func:`atomic_path` does both for a block;
:func:`temporary_beside` and :func:`commit` are its two halves for writers whose file
outlives one block (a rerun recording, the two FMUs renamed only once both compiled).

A target that cannot be written (a folder of that name, a read-only or virtual filesystem,
a full disk) is one :class:`~vatc.errors.VatcOutputError` naming the option and the path:
the temporary file is removed and an existing file at the target is left as it was. The
option is the one the CLI named the path with (:func:`output_folder` remembers it).

Temporary files and folders in use are kept in a registry (:func:`temporary`), so that a
signal that cannot unwind the stack (a second Ctrl-C) still removes them
(:func:`remove_temporaries`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TextIO

import numpy as np

from vatc import interrupts
from vatc.errors import VatcInputError, VatcOutputError

#: target path (absolute) -> the option that named it (for the messages of failed writes)
_OPTIONS: dict[str, str] = {}
#: temporary files and folders that exist now (removed on a hard exit)
_TEMPORARIES: set[Path] = set()
#: longest file name vatc derives from a (scenario) name; file systems allow 255 bytes
MAX_NAME_BYTES = 120


def _key(path: str | os.PathLike) -> str:
    return os.path.abspath(os.fspath(path))


def option_for(path: str | os.PathLike, default: str = "output") -> str:
    """The option that named ``path`` in :func:`output_folder`, else ``default``."""
    return _OPTIONS.get(_key(path), default)


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def output_folder(
    option: str, path: str | os.PathLike, *, create: bool = False, probe: bool = True
) -> Path:
    """The folder ``path`` is to be written in; created when ``create``, else it must exist.

    Every option that names an output file checks it with this before any work is done,
    so a bad path is one line (naming ``option``), exit 2, not an error after the run: the
    folder must exist (or be creatable), ``path`` must not be a folder, and (``probe``) a
    file must be creatable in the folder (a read-only or virtual filesystem is refused
    now). A full disk shows only when writing; the writers then report it the same way.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if create:
        output_dir(option, folder)
    if not folder.is_dir():
        raise VatcInputError(option, "a path in an existing folder", str(path))
    if target.is_dir():
        raise VatcInputError(option, "a file name, not a folder", str(path))
    _OPTIONS[_key(target)] = option
    if probe:
        try:
            fd, name = tempfile.mkstemp(prefix=".vatc-probe.", dir=folder)
        except OSError as err:
            raise VatcOutputError(option, path, _reason(err)) from None
        os.close(fd)
        os.unlink(name)
    return folder


def output_dir(option: str, path: str | os.PathLike) -> Path:
    """The folder ``path`` (an option naming a folder, e.g. --plot, fmu build --out), created
    with its parents if missing; a path that cannot be a folder is one line naming ``option``."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise VatcInputError(
            option, "a folder that can be created", f"{folder}: {_reason(err)}"
        ) from None
    return folder


@contextlib.contextmanager
def temporary(path: str | os.PathLike) -> Iterator[Path]:
    """Register ``path`` (a temporary file or folder) while the block runs; remove it after
    (whatever happens), unless it was renamed away."""
    tmp = Path(path)
    _TEMPORARIES.add(tmp)
    try:
        yield tmp
    finally:
        _remove(tmp)
        _TEMPORARIES.discard(tmp)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait while the block runs (between creating a temporary file and
    registering it, where a signal would leave it behind); delivered right after."""
    held = {signal.SIGINT, signal.SIGTERM}
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask here
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def make_temporary_folder(prefix: str = "vatc-") -> Path:
    """A new folder in TMPDIR (``tempfile.mkdtemp``), registered at once: the CLI removes
    it when the command ends if its owner did not (an exception in the owner's set-up)."""
    with _signals_held():
        folder = Path(tempfile.mkdtemp(prefix=prefix))
        _TEMPORARIES.add(folder)
    return folder


@contextlib.contextmanager
def temporary_folder(prefix: str = "vatc-") -> Iterator[Path]:
    """:func:`make_temporary_folder`, removed after the block whatever happens (like
    ``TemporaryDirectory``, without the window in which a signal leaves it behind)."""
    with temporary(make_temporary_folder(prefix)) as folder:
        yield folder


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    except OSError:
        pass


def remove_temporaries() -> None:
    """Remove every registered temporary file and folder (at the end of a command, and on
    the hard-exit path of a second signal)."""
    for path in list(_TEMPORARIES):
        _remove(path)
    _TEMPORARIES.clear()


interrupts.on_hard_exit(remove_temporaries)  # interrupts cannot import this module (a cycle)


def safe_file_name(name: str, fallback: str = "vatc") -> str:
    """``name`` as one file name: no path separators, no ``..``, no control or special
    characters, no leading dot, at most :data:`MAX_NAME_BYTES` bytes; ``fallback`` if empty.

    A scenario or model name reaches figure file names through this, so a hostile name
    (``../../x``, a NUL, 300 characters) writes nowhere but in the folder the user gave.
    """
    text = re.sub(r"[^A-Za-z0-9._+=-]+", "_", str(name)).strip("._")
    text = text.encode("ascii")[:MAX_NAME_BYTES].decode("ascii").rstrip("._")
    return text or fallback


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a new file gets from ``open``: 0666 less the process umask."""
    return 0o666 & ~_umask()


def temporary_beside(
    path: str | os.PathLike, suffix: str = ".tmp", *, option: str | None = None
) -> Path:
    """A new, unique, empty, registered temporary file in the folder of ``path`` (which must
    exist), to be filled and then moved onto ``path`` by :func:`commit` (or removed by
    :func:`discard`). ``option`` (default: the option that named ``path``) names a failure."""
    target = Path(path)
    option = option or option_for(target)
    folder = output_folder(option, target, probe=False)
    prefix = f".{safe_file_name(target.name)[:60]}."
    with _signals_held():
        try:
            fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
        except OSError as err:
            raise VatcOutputError(option, target, _reason(err)) from None
        os.close(fd)
        _TEMPORARIES.add(Path(name))
    return Path(name)


def commit(tmp: str | os.PathLike, path: str | os.PathLike, *, option: str | None = None) -> Path:
    """Give ``tmp`` the mode a new file gets (0666 less the umask; ``mkstemp`` made it 0600)
    and rename it onto ``path``, atomically; a failure is one :class:`VatcOutputError`
    (``tmp`` is then left for :func:`discard`). Returns ``path``."""
    option = option or option_for(path)
    try:
        os.chmod(tmp, file_mode())
        interrupts.checkpoint()  # a signal that arrived meanwhile: do not commit
        os.replace(tmp, path)
    except IsADirectoryError:  # the target became a folder meanwhile
        raise VatcInputError(option, "a file name, not a folder", str(path)) from None
    except OSError as err:
        raise VatcOutputError(option, path, _reason(err)) from None
    _TEMPORARIES.discard(Path(tmp))
    return Path(path)


def discard(tmp: str | os.PathLike) -> None:
    """Remove a temporary file of :func:`temporary_beside` that is not to be committed."""
    _remove(Path(tmp))
    _TEMPORARIES.discard(Path(tmp))


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, suffix: str = ".tmp", *, option: str | None = None
) -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it gets the umask's mode and is
    renamed onto ``path``, on an error it is removed and ``path`` is left as it was.

    An :class:`OSError` while writing (full disk, read-only filesystem) becomes a
    :class:`VatcOutputError` naming ``option`` (default: the option that named ``path``).
    """
    option = option or option_for(path)
    with temporary(temporary_beside(path, suffix, option=option)) as tmp:
        try:
            yield tmp
        except VatcInputError:
            raise
        except OSError as err:
            raise VatcOutputError(option, path, _reason(err)) from None
        commit(tmp, path, option=option)


def atomic_write_text(path: str | os.PathLike, write: Callable[[TextIO], object]) -> None:
    """Call ``write(file)`` on a temporary text file beside ``path``, then rename it."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as handle:
        write(handle)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` atomically."""
    atomic_write_text(path, lambda handle: handle.write(text))


#: the environment variable that names vatc's cache folder (FMUs, certified constants)
CACHE_ENV = "VATC_CACHE_DIR"


def cache_root() -> tuple[Path, str]:
    """(folder, where it comes from) of vatc's on-disk caches (``fmus/``, ``constants/``):
    ``$VATC_CACHE_DIR``, else ``$XDG_CACHE_HOME/vatc``, else ``~/.cache/vatc``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]), CACHE_ENV
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "vatc", "XDG_CACHE_HOME"
    return Path.home() / ".cache" / "vatc", "the user cache folder"


def source_digest(*packages: str, folders: tuple[str, ...] = (), skip: str = "cache.py") -> str:
    """SHA-256 over the Python sources of ``packages`` as installed (and every file of their
    subfolders ``folders``, e.g. C templates), the cache module ``skip`` left out: the
    version of the code whose output an on-disk cache keeps."""
    from importlib import resources

    h = hashlib.sha256()
    for name in packages:
        package = resources.files(name)
        entries = [p for p in package.iterdir() if p.name.endswith(".py")]
        for folder in folders:
            entries += list(package.joinpath(folder).iterdir())
        for entry in sorted(entries, key=lambda p: p.name):
            if entry.is_file() and entry.name != skip:
                h.update(f"{name}/{entry.name}".encode() + b"\0" + entry.read_bytes() + b"\0")
    return h.hexdigest()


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
