"""An on-disk cache of built FMUs: one build per model structure, not per run.

``vatc cosim`` and ``vatc compare --cosim`` (and a co-simulation sweep) set every value a run
changes through FMU parameters, so two scenarios whose FMUs differ only in parameter start
values can share one build. :func:`cached_fmus` returns the FMUs of a scenario from the cache,
building them (with :func:`vatc.fmu_build.build_fmus`) on a miss.

The key is a SHA-256 over what the binaries are made of:

- the C code CasADi generates for the controller's and the plant's Functions (the
  compiled-in constants live there);
- the FMUs' variable lists (names, types, causality, units, value references, feedthrough,
  identifiers) with the start values of the parameters the caller sets at run time left out;
  every other start value (e.g. the FMUs' own numerics) is part of the key;
- vatc's version and a digest of the builder's own sources (Python modules and C templates),
  casadi's and fmpy's versions and platform, the C compiler (``$CC`` and its ``--version``)
  and its flags.

Where: :func:`vatc.outputs.cache_root` (``$VATC_CACHE_DIR``, else ``$XDG_CACHE_HOME/vatc``, else
``~/.cache/vatc``); entries are
``fmus/<key>/`` with both FMUs and a ``manifest.json`` (the key and each FMU's SHA-256).
Concurrency: an entry is built in a temporary folder beside it and renamed into place in one
step (a process that loses the race uses the winner's entry); an entry whose manifest or FMUs
do not check out is moved aside and rebuilt.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import uuid
from collections.abc import Collection, Mapping
from functools import cache
from pathlib import Path
from typing import Any

from vatc.errors import VatcInputError
from vatc.outputs import CACHE_ENV as ENV
from vatc.outputs import cache_root, source_digest, temporary
from vatc.scenarios import Scenario

MANIFEST = "manifest.json"
ROLES = ("controller", "plant")


@cache
def _builder_digest() -> str:
    """SHA-256 over the builder's Python sources and C templates (as installed)."""
    return source_digest("vatc.fmu_build", folders=("templates",))


@cache
def _compiler_identity(command: tuple[str, ...]) -> str:
    try:
        proc = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"{command}: {type(err).__name__}"  # the build itself will report it
    return f"{command}: {proc.stdout.strip()}"


def _masked_spec(spec: Any, settable: Collection[str]) -> dict:
    data = dataclasses.asdict(spec)
    data.pop("default_experiment", None)  # the master sets start and stop times
    for var in data.get("variables", []):
        if var.get("causality") == "parameter" and var.get("name") in settable:
            var["start"] = None
    return data


def cache_key(scenario: Scenario, settable: Mapping[str, Collection[str]]) -> str:
    """The content hash of the module docstring; ``settable``: role -> parameter names."""
    import casadi
    import fmpy

    from vatc import __version__
    from vatc.fmu_build import builder
    from vatc.fmu_build.codegen import ControllerFunctions, PlantFunctions, generate_c
    from vatc.model import model_of

    ctrl = ControllerFunctions(model_of(scenario.model))
    plant = PlantFunctions(scenario.plant_model())
    specs = dict(zip(ROLES, builder.fmu_specs(scenario, ctrl), strict=True))
    content = {
        "vatc": __version__,
        "builder": _builder_digest(),
        "casadi": casadi.__version__,
        "fmpy": [fmpy.__version__, fmpy.platform],
        "compiler": _compiler_identity(tuple(builder.compiler())),
        "cflags": list(builder.CFLAGS),
        "controller_c": generate_c([ctrl.outputs, ctrl.step])[0],
        "plant_c": generate_c([plant.dynamics])[0],
        "specs": {role: _masked_spec(specs[role], settable.get(role, ())) for role in ROLES},
    }
    text = json.dumps(content, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _valid(entry: Path, key: str) -> bool:
    """The entry's manifest names ``key`` and both FMUs are there with their hashes."""
    try:
        manifest = json.loads((entry / MANIFEST).read_text(encoding="utf-8"))
        return manifest.get("key") == key and all(
            _sha256(entry / f"{role}.fmu") == manifest["sha256"][role] for role in ROLES
        )
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _discard(entry: Path) -> None:
    """Move a bad entry aside (one rename, so no other process sees it half-removed)."""
    trash = entry.with_name(f".trash-{entry.name}-{uuid.uuid4().hex}")
    try:
        os.replace(entry, trash)
    except OSError:
        return  # gone already, or another process moved it
    shutil.rmtree(trash, ignore_errors=True)


def cached_fmus(
    scenario: Scenario, settable: Mapping[str, Collection[str]]
) -> tuple[dict[str, Path], bool]:
    """({"controller": path, "plant": path}, built): the FMUs of ``scenario`` from the cache.

    ``settable``: role -> the parameters the caller sets at run time (their start values are
    not part of the key). ``built`` says whether this call compiled them (a miss).
    """
    from vatc.fmu_build import build_fmus

    root, origin = cache_root()
    folder = root / "fmus"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise VatcInputError(
            origin, f"a writable cache folder (or set {ENV})", f"{folder}: {err.strerror}"
        ) from None
    key = cache_key(scenario, settable)
    entry = folder / key
    paths = {role: entry / f"{role}.fmu" for role in ROLES}
    if _valid(entry, key):
        return paths, False
    if entry.exists():
        _discard(entry)
    work = Path(tempfile.mkdtemp(prefix=f".build-{key[:16]}-", dir=folder))
    # registered: removed on any exit, a second Ctrl-C's hard exit included
    with temporary(work):
        built = build_fmus(scenario, work)
        files = {"controller": built.controller, "plant": built.plant}
        for role, path in files.items():
            if path.name != f"{role}.fmu":
                os.replace(path, work / f"{role}.fmu")
        manifest = {
            "key": key,
            "scenario": scenario.name,
            "sha256": {role: _sha256(work / f"{role}.fmu") for role in ROLES},
        }
        (work / MANIFEST).write_text(json.dumps(manifest, indent=2), encoding="utf-8")
        try:
            os.rename(work, entry)  # atomic; fails if another process put its entry first
        except OSError:
            if not _valid(entry, key):
                raise
    return paths, True
