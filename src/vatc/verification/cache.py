"""A cache of certified constants: one branch and bound per arm, shared by every command.

``vatc verify`` (and its ``--suggest`` synthesis), the W bound of ``vatc cosim``'s traces
and the ``verify`` points of a sweep all take the constants of P2–P4 and η through
:func:`certified_constants`: from this process's memory, else from disk, else computed by
:func:`.constants.compute_constants` and stored. :func:`cached_constants` looks only (it
never starts a search).

Where: ``constants/<key>.json`` under :func:`vatc.outputs.cache_root` (``$VATC_CACHE_DIR``,
``$XDG_CACHE_HOME/vatc`` or ``~/.cache/vatc``, the FMU cache's root), written atomically
(:func:`vatc.outputs.write_text`). ``VATC_CONSTANTS_CACHE=off`` (or ``vatc verify
--no-cache``) neither reads nor writes it.

The key is a SHA-256 over what the values depend on: the model's structure and parameters
(the arm's description without its name or file path), the trajectory and horizon (the
bounds of A.1), rtol, and the method's version (a digest of the sources of
:mod:`vatc.verification`, :mod:`vatc.model` and :mod:`vatc.control`, vatc's, casadi's and
numpy's versions). The budget is not in the key but in the entry, beside whether every
search converged: a converged entry serves any budget; an entry stopped by its budget
serves only a budget no larger (per method's boxes and in seconds), so a later run with a
larger budget is never handed a looser result as if it were the best one; it searches again
and its result replaces the entry.

Only results that came back from the searches are stored (converged, or stopped at their
budget with a valid bound); an interrupted search stores nothing. An entry that does not
check out (unreadable, another key, a digest that does not match its content, a constant
missing, of the wrong side or with its certified value on the wrong side of its attained
one) is ignored and recomputed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vatc.control import Trajectory
from vatc.errors import VatcInputError, VatcOutputError
from vatc.model import ArmDescription, SpatialArmDescription
from vatc.outputs import cache_root, source_digest, write_text
from vatc.verification.branch_bound import RTOL
from vatc.verification.constant_table import CONSTANT_NAMES, DEFAULT_BOXES, SPECS, URDF_RTOL

if TYPE_CHECKING:
    from vatc.scenarios import Scenario
    from vatc.verification.constants import Budget, Constants

FORMAT = 1
ENV = "VATC_CONSTANTS_CACHE"  # "off" (or 0, no, false): neither read nor write the disk
FOLDER = "constants"
#: the in-memory layer: a sweep worker verifies many points of one arm, but over the arm's
#: parameters every key is new, so only the last few are kept
MEMORY_SIZE = 8
_MEMORY: OrderedDict[tuple, Constants] = OrderedDict()
#: fields of a description that name it but change no value
_NAMING = ("name", "urdf")
METHODS = tuple(DEFAULT_BOXES)

Arm = ArmDescription | SpatialArmDescription


def default_rtol(arm: Arm) -> float:
    """The default branch-and-bound tolerance: 1e-3 for two links and for planar arms with
    absolute angles (their closed forms are cheap), 1e-2 for relative angles, and
    :data:`.constant_table.URDF_RTOL` for URDF arms (their trig q-box searches are the
    longest: the boxes needed grow steeply as the tolerance shrinks, and verified PD's λm,
    λM use that floor anyway)."""
    if arm.n <= 2 or (isinstance(arm, ArmDescription) and arm.angles == "absolute"):
        return RTOL
    return 1e-2 if isinstance(arm, ArmDescription) else URDF_RTOL


@dataclass
class Certified:
    """Constants and where they came from: ``"computed"``, ``"memory"`` or ``"disk"``."""

    constants: Constants
    source: str
    path: Path | None = None


def enabled() -> bool:
    """Whether the disk cache is in use (``$VATC_CONSTANTS_CACHE`` not off)."""
    return os.environ.get(ENV, "").strip().lower() not in ("off", "0", "no", "false")


@cache
def method_digest() -> str:
    """The method's version: its sources and the versions of what computes with them."""
    import numpy

    from vatc import __version__

    sources = source_digest("vatc.verification", "vatc.model", "vatc.control")
    return f"{__version__}:{metadata.version('casadi')}:{numpy.__version__}:{sources}"


def _description(arm: Arm) -> dict:
    data = dataclasses.asdict(arm)
    for name in _NAMING:
        data.pop(name, None)
    return {"type": type(arm).__name__, **data}


def cache_key(arm: Arm, trajectory: Trajectory, horizon: float, rtol: float) -> str:
    """The SHA-256 of the module docstring (the budget is kept in the entry, not the key)."""
    content = {
        "format": FORMAT,
        "method": method_digest(),
        "model": _description(arm),
        "trajectory": dataclasses.asdict(trajectory),
        "horizon": float(horizon),
        "rtol": float(rtol),
    }
    text = json.dumps(content, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def entry_path(arm: Arm, trajectory: Trajectory, horizon: float, rtol: float) -> Path:
    """Where the entry of these inputs lives (whether or not it exists)."""
    return cache_root()[0] / FOLDER / f"{cache_key(arm, trajectory, horizon, rtol)}.json"


def covers(stored: Budget, wanted: Budget) -> bool:
    """A search stopped at ``stored`` went at least as far as one with ``wanted`` would:
    no more boxes per method, and a time limit no longer (None: no limit)."""
    if any(wanted.boxes_for(m) > stored.boxes_for(m) for m in METHODS):
        return False
    limit, asked = stored.time_limit(), wanted.time_limit()
    return limit is None or (asked is not None and asked <= limit)


def _digest(payload: Mapping) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _payload(constants: Constants) -> dict:
    budget = constants.budget
    return {
        "rtol": constants.rtol,
        "budget": None if budget is None else {"boxes": budget.boxes, "seconds": budget.seconds},
        "converged": constants.converged,
        "constants": {c.name: dataclasses.asdict(c) for c in constants.items()},
    }


def _number(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(x):
        raise ValueError(f"not a number: {x!r}")
    return float(x)


def _from_payload(payload: Mapping, rtol: float) -> Constants:
    """The entry's constants; ValueError (or KeyError, TypeError) if one does not check out."""
    from vatc.verification.constants import Budget, Constant, Constants

    if _number(payload["rtol"]) != rtol or set(payload["constants"]) != set(CONSTANT_NAMES):
        raise ValueError("another rtol, or other constants")
    found = {}
    fields = {f.name for f in dataclasses.fields(Constant)}
    for name, data in payload["constants"].items():
        if set(data) != fields or data["name"] != name or data["kind"] != SPECS[name].bound:
            raise ValueError(f"{name}: fields")
        c = Constant(**data)
        certified, attained = _number(c.certified), _number(c.attained)
        wrong_side = certified < attained if c.kind == "upper" else certified > attained
        if wrong_side or not isinstance(c.converged, bool):
            raise ValueError(f"{name}: certified on the wrong side of attained")
        found[name] = c
    raw = payload["budget"]
    budget = None if raw is None else Budget(boxes=raw["boxes"], seconds=raw["seconds"])
    constants = Constants(**found, rtol=rtol, budget=budget)
    if constants.converged != payload["converged"]:
        raise ValueError("converged")
    return constants


def _read(path: Path, key: str, rtol: float, budget: Budget) -> Constants | None:
    """The entry at ``path`` if it checks out and serves ``budget``, else None."""
    from vatc.verification.constants import Budget

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        payload = data["payload"]
        if data["format"] != FORMAT or data["key"] != key or data["digest"] != _digest(payload):
            return None
        constants = _from_payload(payload, rtol)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # missing, or does not check out: computed again
    if constants.converged or covers(constants.budget or Budget(), budget):
        return constants
    return None


def _write(path: Path, key: str, constants: Constants) -> str | None:
    """Store the entry (atomically); the reason it could not be, or None."""
    if any(math.isnan(c.certified) for c in constants.items()):
        return "a certified value is not a number"
    payload = _payload(constants)
    data = {"format": FORMAT, "key": key, "digest": _digest(payload), "payload": payload}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps(data, indent=1, sort_keys=True))
    except (OSError, VatcOutputError, VatcInputError) as err:
        return str(err)
    return None


def obtain(
    arm: Arm,
    trajectory: Trajectory,
    horizon: float,
    *,
    rtol: float | None = None,
    budget: Budget | None = None,
    progress: Callable[[str], None] | None = None,
    compute: bool = True,
    use_disk: bool | None = None,
) -> Certified | None:
    """The constants from memory, disk or (``compute``) a new search; None if not cached and
    not ``compute``. ``use_disk`` None: :func:`enabled`."""
    from vatc.verification.constants import Budget

    rtol = default_rtol(arm) if rtol is None else float(rtol)
    budget = budget or Budget()
    horizon = float(horizon)
    memory_key = (arm, trajectory, horizon, rtol, budget)
    if memory_key in _MEMORY:
        _MEMORY.move_to_end(memory_key)
        return Certified(_MEMORY[memory_key], "memory")
    disk = enabled() if use_disk is None else use_disk
    key = cache_key(arm, trajectory, horizon, rtol) if disk else ""
    path = cache_root()[0] / FOLDER / f"{key}.json"
    found = _read(path, key, rtol, budget) if disk else None
    if found is not None:
        _remember(memory_key, found)
        if progress:
            progress(f"certified constants from the cache ({path})")
        return Certified(found, "disk", path)
    if not compute:
        return None
    from vatc.model import model_of
    from vatc.verification.constants import compute_constants

    constants = compute_constants(
        model_of(arm), trajectory, horizon, rtol=rtol, budget=budget, progress=progress
    )
    _remember(memory_key, constants)
    if disk:
        failed = _write(path, key, constants)
        if failed and progress:
            progress(f"certified constants not cached: {failed}")
    return Certified(constants, "computed", path if disk else None)


def _remember(key: tuple, constants: Constants) -> None:
    _MEMORY[key] = constants
    while len(_MEMORY) > MEMORY_SIZE:
        _MEMORY.popitem(last=False)


def certified_constants(
    scenario: Scenario, progress: Callable[[str], None] | None = None
) -> Constants:
    """The certified constants of ``scenario``'s arm and trajectory as ``vatc verify``
    computes them by default (:func:`default_rtol`, the default budget, so the commands
    share one entry): cached, else computed and stored. ``progress``: the search's lines."""
    found = obtain(scenario.model, scenario.trajectory, scenario.horizon, progress=progress)
    assert found is not None  # compute=True
    return found.constants


def cached_constants(scenario: Scenario) -> Constants | None:
    """:func:`certified_constants` if memory or disk holds them, else None: never a search."""
    found = obtain(scenario.model, scenario.trajectory, scenario.horizon, compute=False)
    return None if found is None else found.constants


def clear_memory() -> None:
    """Forget the in-memory layer (tests; the disk entries stay)."""
    _MEMORY.clear()


__all__ = [
    "Certified",
    "cache_key",
    "cached_constants",
    "certified_constants",
    "covers",
    "default_rtol",
    "entry_path",
    "obtain",
]
