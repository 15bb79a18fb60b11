"""The record of one closed-loop run, and its writers (CSV, JSON), all atomic.

Writers write a temporary file beside the target and ``os.replace`` it, so a reader never sees
a half-written file (not even after an interrupted run).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import ClassVar, TextIO, TypeVar

import numpy as np

from vatc.outputs import atomic_write_text

R = TypeVar("R", bound="SimulationResult")


@dataclass
class SimulationResult:
    """One run on the uniform grid ``time = k · step``, k = 0 … N−1.

    Arrays: ``time (N,)``; ``q, dq, q_ref, dq_ref, ddq_ref, e, tau (N, n)``;
    ``theta_hat (N, l)``; ``lam (N,)`` (λ(t) of (12)). ``theta`` is the plant's true θ.
    ``e = q − q_d`` (q̃). ``tau`` is the torque of (11) the controller applies (without the
    plant's disturbance). After a divergence the arrays stop at ``diverged_at``.
    The co-simulation's :class:`vatc.cosim.master.CosimResult` is one of these with more traces.
    """

    #: the arrays with one row per grid point
    traces: ClassVar[tuple[str, ...]] = (
        "time", "q", "dq", "q_ref", "dq_ref", "ddq_ref", "e", "tau", "theta_hat", "lam",
    )  # fmt: skip
    #: the CSV columns after ``time``, in order: a 2-D trace gives ``name[i]`` (1-based)
    csv_traces: ClassVar[tuple[str, ...]] = ("q", "dq", "q_ref", "e", "tau", "theta_hat")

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

    @property
    def dq_norm(self) -> np.ndarray:
        """‖q̇(t)‖ on the grid (compare with γ̄ of A2)."""
        return np.linalg.norm(self.dq, axis=1)

    def max_speed(self) -> float | None:
        """max_t ‖q̇(t)‖ along the run (compare with γ̄ of A2); ``None`` for an empty run."""
        return float(np.max(self.dq_norm)) if len(self.time) else None

    def metrics(self) -> dict:
        """:func:`vatc.simulation.metrics.tracking_metrics` of this run (``{}`` if empty)."""
        from vatc.simulation.metrics import tracking_metrics

        if len(self.time) == 0:
            return {}
        return tracking_metrics(self.time, self.e, self.theta_hat, self.theta)

    def tail_metrics(self) -> dict:
        """:func:`vatc.simulation.metrics.tail_metrics` of this run (last 20%; ``{}`` if empty)."""
        from vatc.simulation.metrics import tail_metrics

        if len(self.time) == 0:
            return {}
        return tail_metrics(self.time, self.e, self.theta_hat, self.theta)

    def effort_metrics(self) -> dict:
        """:func:`vatc.simulation.metrics.effort_metrics` of τ (``{}`` if empty)."""
        from vatc.simulation.metrics import effort_metrics

        if len(self.time) == 0:
            return {}
        return effort_metrics(self.time, self.tau)

    def all_metrics(self) -> dict:
        """Tracking, tail and effort metrics in one mapping (the rows of every table)."""
        return {**self.metrics(), **self.tail_metrics(), **self.effort_metrics()}

    def rows(self: R, first: int) -> R:
        """The same run (of the same type) from row ``first`` on: views of :attr:`traces`."""
        return replace(self, **{n: getattr(self, n)[first:] for n in self.traces})

    def csv_columns(self) -> dict[str, np.ndarray]:
        """The documented CSV columns: ``time``, then :attr:`csv_traces` (``time, q[i], dq[i],
        q_ref[i], e[i], tau[i], theta_hat[j]``, plus ``V`` for a co-simulation).

        Names follow FMI array notation, 1-based (``q[1]``), in that order.
        """
        cols: dict[str, np.ndarray] = {"time": self.time}
        for name in self.csv_traces:
            values = getattr(self, name)
            if values.ndim == 1:
                cols[name] = values
                continue
            for i in range(values.shape[1]):
                cols[f"{name}[{i + 1}]"] = values[:, i]
        return cols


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

    def write(handle: TextIO) -> None:
        handle.write(",".join(names) + "\n")
        np.savetxt(handle, table, fmt="%.17g", delimiter=",")

    atomic_write_text(path, write)


def write_summary_csv(path: str | os.PathLike, runs: Mapping[str, Mapping]) -> None:
    """One row per run (``label``, then every metric; a per-joint metric such as
    ``max_abs_tau`` gives ``max_abs_tau[1]``, ``max_abs_tau[2]``, ...), atomic. An empty
    cell is a metric that has no value (e.g. a settling time never reached)."""
    columns: list[str] = []
    rows = []
    for label, metrics in runs.items():
        row: dict[str, object] = {"label": label}
        for key, value in metrics.items():
            if isinstance(value, (list, tuple, np.ndarray)):
                row.update({f"{key}[{i + 1}]": v for i, v in enumerate(value)})
            else:
                row[key] = value
        columns += [c for c in row if c not in columns]
        rows.append(row)

    def cell(value: object) -> str:
        if value is None:
            return ""
        if isinstance(value, (float, np.floating)):
            return f"{float(value):.17g}"
        return str(value)

    def write(handle: TextIO) -> None:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([cell(row.get(c)) for c in columns])

    atomic_write_text(path, write)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_csv` back into name -> array."""
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().strip().split(",")
        data = np.loadtxt(handle, delimiter=",", ndmin=2)
    return {name: data[:, i] for i, name in enumerate(names)}
