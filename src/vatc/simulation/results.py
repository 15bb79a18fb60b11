"""The record of one closed-loop run, and its writers (CSV, JSON), all atomic.

Writers write a temporary file beside the target and ``os.replace`` it, so a reader never sees
a half-written file (not even after an interrupted run).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vatc.errors import VatcInputError


@dataclass
class SimulationResult:
    """One run on the uniform grid ``time = k · step``, k = 0 … N−1.

    Arrays: ``time (N,)``; ``q, dq, q_ref, dq_ref, ddq_ref, e, tau (N, n)``;
    ``theta_hat (N, l)``; ``lam (N,)`` (λ(t) of (12)). ``theta`` is the plant's true θ.
    ``e = q − q_d`` (q̃). ``tau`` is the torque of (11) the controller applies (without the
    plant's disturbance). After a divergence the arrays stop at ``diverged_at``.
    """

    scenario_name: str
    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    ddq_ref: np.ndarray
    e: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    lam: np.ndarray
    theta: np.ndarray
    diverged_at: float | None = None
    divergence_reason: str = ""
    rtol: float = 0.0
    atol: float = 0.0
    wall_time: float = 0.0
    theta_names: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None

    def max_speed(self) -> float:
        """max_t ‖q̇(t)‖ along the run (compare with γ̄ of A2)."""
        return float(np.max(np.linalg.norm(self.dq, axis=1)))

    def metrics(self) -> dict:
        """:func:`vatc.simulation.metrics.tracking_metrics` of this run."""
        from vatc.simulation.metrics import tracking_metrics

        return tracking_metrics(self.time, self.e, self.theta_hat, self.theta)

    def tail_metrics(self) -> dict:
        """:func:`vatc.simulation.metrics.tail_metrics` of this run (last 20%)."""
        from vatc.simulation.metrics import tail_metrics

        return tail_metrics(self.time, self.e, self.theta_hat, self.theta)


def standard_columns(result: SimulationResult) -> dict[str, np.ndarray]:
    """The documented CSV columns: time, q[i], dq[i], q_ref[i], e[i], tau[i], theta_hat[j].

    Names follow FMI array notation, 1-based (``q[1]``), in that order.
    """
    cols: dict[str, np.ndarray] = {"time": result.time}
    for name in ("q", "dq", "q_ref", "e", "tau", "theta_hat"):
        values = getattr(result, name)
        for i in range(values.shape[1]):
            cols[f"{name}[{i + 1}]"] = values[:, i]
    return cols


def _atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(file)`` on a temporary file in the target's folder, then rename it."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise VatcInputError("output", "a path in an existing folder", str(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            write(handle)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_csv(path: str | os.PathLike, columns: Mapping[str, np.ndarray]) -> None:
    """Write ``columns`` (name -> 1-D array, all the same length) as CSV with a header row.

    Values are written with 17 significant digits (they read back bit for bit). Atomic:
    temporary file + ``os.replace``.
    """
    names = list(columns)
    if not names:
        raise ValueError("write_csv: no columns")
    arrays = [np.asarray(columns[k], dtype=float) for k in names]
    lengths = {a.shape for a in arrays}
    if any(a.ndim != 1 for a in arrays) or len(lengths) != 1:
        raise ValueError(f"write_csv: columns must be 1-D of one length, got {sorted(lengths)}")
    for name in names:
        if "," in name or '"' in name or "\n" in name:
            raise ValueError(f"write_csv: column name {name!r} needs quoting")
    table = np.column_stack(arrays)

    def write(handle) -> None:
        handle.write(",".join(names) + "\n")
        np.savetxt(handle, table, fmt="%.17g", delimiter=",")

    _atomic_write(path, write)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_csv` back into name -> array."""
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().strip().split(",")
        data = np.loadtxt(handle, delimiter=",", ndmin=2)
    return {name: data[:, i] for i, name in enumerate(names)}


def _jsonable(value):
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        x = float(value)
        return x if math.isfinite(x) else None  # JSON has no inf/nan
    if isinstance(value, np.integer):
        return int(value)
    return value


def to_json(data: Mapping) -> str:
    """``data`` as JSON text; numpy numbers become plain numbers, inf/nan become null."""
    return json.dumps(_jsonable(data), indent=2)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` atomically (temporary file + ``os.replace``)."""
    _atomic_write(path, lambda handle: handle.write(text))
