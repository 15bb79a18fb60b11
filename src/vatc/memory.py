"""How much memory a run will hold, estimated before anything is allocated, and the limit.

A tiny step or a huge horizon asks for arrays no machine has (``--step 1e-9`` over 10 s:
1e10 rows). Each long command estimates the arrays it is about to hold from the sizes alone
(joints n, unknown parameters l, grid points, samples) and refuses, as one line naming the
option and the estimate, a run beyond the limit, instead of a numpy ``ArrayMemoryError``
traceback or a swap storm.

The limit is half of the machine's physical memory; ``vatc --max-memory SIZE`` (or the
environment variable ``VATC_MAX_MEMORY``, e.g. ``64G``) sets another. The estimates count
every float array the stages keep (8 bytes each), with the copies their writers make; they
are meant to be within a factor of two of the peak, not exact.
"""

from __future__ import annotations

import math
import os
import re

from vatc.errors import VatcInputError

ENV = "VATC_MAX_MEMORY"
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
_limit: dict[str, int | None] = {"bytes": None}


def parse_size(text: str, field: str = "--max-memory") -> int:
    """``"512M"``, ``"8G"``, ``"1.5T"`` or a number of bytes, as bytes."""
    match = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([KMGT]?)(?:i?B)?\s*", str(text), re.I)
    if not match:
        raise VatcInputError(field, "a size such as 512M, 8G or 1.5T", text)
    value = float(match.group(1)) * _UNITS[match.group(2).upper()]
    if not math.isfinite(value) or value < 1 or value > 2**62:
        raise VatcInputError(field, "a size from 1 byte to 4 EiB", text)
    return int(value)


def physical_memory() -> int | None:
    """The machine's physical memory in bytes (None where the OS does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def set_limit(size: int | None) -> None:
    """Set the limit (bytes) for this process; None: back to the default."""
    _limit["bytes"] = size


def limit() -> int:
    """The memory limit in bytes: :func:`set_limit`, else ``$VATC_MAX_MEMORY``, else half of
    the physical memory (8 GiB where it is unknown)."""
    if _limit["bytes"] is not None:
        return int(_limit["bytes"])
    if os.environ.get(ENV):
        return parse_size(os.environ[ENV], ENV)
    memory = physical_memory()
    return memory // 2 if memory else 8 * 2**30


def size_text(size: float) -> str:
    """Bytes as ``"74.5 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if size < 1024 or unit == "PiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.3g} {unit}"
        size /= 1024
    return f"{size:.3g} PiB"  # pragma: no cover


def grid_points(horizon: float, step: float) -> float:
    """Points of the grid k·step over [0, horizon] (a float: it may be astronomically large);
    0 for a step that is no step (the grid check reports that one)."""
    if not (math.isfinite(step) and step > 0 and math.isfinite(horizon) and horizon >= 0):
        return 0.0
    return horizon / step + 1


def simulation_bytes(n: int, l: int, parameters: int, points: float) -> float:
    """The reference simulation (:func:`vatc.simulation.monolithic.simulate`) of an arm with
    n joints and l unknown parameters on ``points`` grid points: the states (2n + l) as
    chunks and stacked, the noise (n), the parameter vector per point (``parameters``),
    the outputs (5n + 1) from CasADi and as arrays, the result's copies and the CSV table."""
    states = 2 * n + l
    per_point = 3 * states + n + parameters + 2 * (5 * n + 1) + (1 + 5 * n + l)
    return 8.0 * per_point * points


def cosim_bytes(n: int, l: int, points: float, runs: int = 1) -> float:
    """The co-simulation (:class:`vatc.cosim.master.Master`) of ``runs`` runs on ``points``
    communication points: inputs (5n) and outputs (3n + l + 1) per row, the reference as
    CasADi and numpy arrays (6n), V and time, the CSV table (1 + 5n + l + 1)."""
    per_point = 5 * n + (3 * n + l + 1) + 6 * n + 2 + (2 + 5 * n + l)
    return 8.0 * per_point * points * runs


def verification_bytes(n: int, l: int, samples: int, boxes: int = 200_000) -> float:
    """``vatc verify``: the Lyapunov samples (states q, q̃, q̃̇, θ̃ and t, with CasADi's
    copies) and the branch and bound's live boxes (bounds of up to 4n + 1 coordinates,
    kept and bisected: about six copies). The reference run is counted by the simulation."""
    sample_floats = samples * (3 * n + l + 1) * 6
    box_floats = boxes * (4 * n + 1) * 2 * 6
    return 8.0 * (sample_floats + box_floats)


def require(estimate: float, field: str, what: str, remedy: str, source: str | None = None) -> None:
    """Refuse (:class:`VatcInputError` naming ``source`` and ``field``) a run whose
    ``estimate`` (bytes) exceeds :func:`limit`; ``what`` says what was asked (``"1e+10
    steps"``), ``remedy`` how to ask for less (``"a larger --step"``); ``source``: the file
    or option that set ``field`` (:meth:`vatc.scenarios.Scenario.source_of`), None when
    ``field`` is an option itself."""
    cap = limit()
    if estimate <= cap:
        return
    raise VatcInputError(
        field,
        f"a run that fits in the memory limit of {size_text(cap)} ({remedy}, or raise the "
        f"limit with vatc --max-memory SIZE)",
        f"{what} needing about {size_text(estimate)}",
        source,
    )


def steps_text(points: float) -> str:
    """A grid size as ``"1e+10 steps"`` or ``"10000 steps"``."""
    steps = max(points - 1, 0)
    return f"{steps:.3g} steps" if steps >= 1e6 else f"{steps:.0f} steps"


def require_simulation(
    n: int, l: int, horizon: float, step: float, field: str = "step", source: str | None = None
) -> None:
    """Refuse a reference simulation beyond the limit (before anything is derived or held);
    the refusal names ``source`` (what set the step) and ``field``.

    The parameter vector of the closed loop has 3l + 9n + 7 entries at most (gains, Γ, λ's
    coefficients, θ̂ anchor, θ0 of model and plant, disturbance)."""
    points = grid_points(horizon, step)
    estimate = simulation_bytes(n, l, 3 * l + 9 * n + 7, points)
    require(estimate, field, steps_text(points), "a larger step or a shorter horizon", source)


def require_cosim(
    n: int,
    l: int,
    horizon: float,
    step: float,
    runs: int = 1,
    field: str = "--step",
    source: str | None = None,
) -> None:
    """Refuse a co-simulation (``runs`` runs kept) beyond the limit, before the FMUs are built;
    the refusal names ``source`` (what set the step, None for the option) and ``field``."""
    points = grid_points(horizon, step)
    what = steps_text(points) + (f" × {runs} runs" if runs > 1 else "")
    remedy = "a larger --step or a shorter horizon"
    require(cosim_bytes(n, l, points, runs), field, what, remedy, source)


def require_verification(n: int, l: int, samples: int, boxes: int = 200_000) -> None:
    """Refuse a verification whose samples and boxes exceed the limit."""
    estimate = verification_bytes(n, l, samples, boxes)
    require(estimate, "--samples", f"{samples} samples, {boxes} boxes", "fewer --samples")
