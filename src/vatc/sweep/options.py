"""A sweep's run options (``[run]`` of the spec) and the columns of its result rows.

:class:`RunOptions` is what every point runs (``run.what``, the laws, noise, tolerances, the
parts of a verification, the metrics kept); :func:`parse_run` validates the ``[run]`` table
into it. A point's options travel to the Dask workers as plain data
(:meth:`RunOptions.to_mapping`, read back with :meth:`RunOptions.from_mapping`).

The row schema is written here once: ``point`` and ``hash`` (:data:`HEAD`), the varied keys,
the metric columns (:meth:`RunOptions.metric_columns`), then :data:`TAIL` (``status``,
``reason``, ``worker``, ``wall_time``); :func:`result_row` builds a row in that shape, the
worker's (:mod:`vatc.sweep.run`) and the driver's for a point whose task failed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from vatc.control.schedules import LAWS
from vatc.errors import VatcInputError
from vatc.simulation.metrics import METRIC_KEYS
from vatc.simulation.tolerances import ODE_ATOL, ODE_RTOL
from vatc.verification.constant_table import CONDITION_KEYS, CONSTANT_NAMES

KINDS = ("simulate", "compare", "cosim", "verify")
VERIFY_PARTS = ("constants", "conditions", "lyapunov", "invariance")
#: metrics of one run of one law (simulate, compare, cosim)
RUN_METRICS = (*METRIC_KEYS, "tail_rms_error", "tail_max_theta_error", "max_speed", "diverged_at")
#: options a ``run.<name>`` axis or draw may set (numbers)
RUN_NUMBERS = ("sigma", "dq_noise", "seed", "ode_rtol", "ode_atol", "step")
STATUSES = ("ok", "diverged", "error")
#: the columns of every row before the varied keys, and after the metrics (Arrow type names)
HEAD = (("point", "int64"), ("hash", "string"))
TAIL = (("status", "string"), ("reason", "string"), ("worker", "string"), ("wall_time", "float64"))
_LISTS = ("laws", "verify", "metrics")


@dataclass(frozen=True)
class RunOptions:
    """The options of ``[run]`` (docs/sweeps.md), with their defaults.

    ``laws`` is filled by :func:`parse_run` (simulate/cosim: variant; compare: variant,
    traditional, and sigma if ``sigma`` is given; verify: none); ``metrics`` is ``None`` for
    all of them. Numbers keep the type the spec gave them (a point's hash is their JSON).
    """

    what: str = "compare"
    laws: tuple[str, ...] = ()
    sigma: float | None = None
    dq_noise: float = 0.0
    seed: int = 0
    ode_rtol: float = ODE_RTOL
    ode_atol: float = ODE_ATOL
    step: float | None = None  # cosim: the FMU communication step (default: the scenario's)
    verify: tuple[str, ...] = ("constants", "conditions")
    metrics: tuple[str, ...] | None = None

    def to_mapping(self) -> dict[str, Any]:
        """Plain data (arrays as lists): a point's payload and the input of its hash."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _LISTS:
            if out[name] is not None:
                out[name] = list(out[name])
        return out

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> RunOptions:
        """Back from :meth:`to_mapping` (a payload: validated when the spec was loaded)."""
        values = dict(data)
        for name in _LISTS:
            if values.get(name) is not None:
                values[name] = tuple(values[name])
        return cls(**values)

    def metric_columns(self) -> list[str]:
        """The metric columns of a row: ``<law>.<metric>``, or those of a verification."""
        if self.what == "verify":
            return verify_columns(self.verify, self.metrics)
        return [
            f"{law}.{m}"
            for law in self.laws
            for m in (RUN_METRICS if self.metrics is None else self.metrics)
        ]


def verify_columns(parts: Sequence[str], metrics: Sequence[str] | None) -> list[str]:
    """The metric columns of a verify point with these parts (``metrics`` filters them)."""
    columns = ["holds"] + [f"cond.{k}.margin" for k in CONDITION_KEYS]
    if "constants" in parts:
        columns += [f"const.{name}" for name in CONSTANT_NAMES]
    if "invariance" in parts:
        columns += ["invariance.v_max", "invariance.dq_max"]
    if "lyapunov" in parts:
        columns += ["lyapunov.counterexample"]
    return columns if metrics is None else [c for c in columns if c in metrics]


def result_row(
    index: int,
    hash: str,
    values: Mapping[str, Any],
    metrics: Mapping[str, Any],
    *,
    status: str,
    reason: str,
    wall_time: float | None,
    worker: str,
) -> dict[str, Any]:
    """One result row: :data:`HEAD`, the varied ``values``, ``metrics``, then :data:`TAIL`."""
    return {
        "point": index,
        "hash": hash,
        **values,
        **metrics,
        "status": status,
        "reason": reason,
        "wall_time": wall_time,
        "worker": worker,
    }


def finite_number(value: object, field: str, *, integer: bool = False) -> float:
    """``value`` if it is a finite number (an integer with ``integer``), else the error naming
    ``field``: the one check of a spec's numbers."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise VatcInputError(field, "a finite number", value)
    if integer and not float(value).is_integer():
        raise VatcInputError(field, "an integer", value)
    return value


def parse_run(table: object) -> RunOptions:
    """The ``[run]`` table validated; an error names ``run.<option>`` (and the spec file, added
    by the loader)."""
    if not isinstance(table, Mapping):
        raise VatcInputError("run", "a table", table)
    names = [f.name for f in fields(RunOptions)]
    for k in table:
        if k not in names:
            raise VatcInputError(f"run.{k}", "one of " + ", ".join(names), k)
    run: dict[str, Any] = {**RunOptions().to_mapping(), "laws": None, **table}
    if run["what"] not in KINDS:
        raise VatcInputError("run.what", " | ".join(KINDS), run["what"])
    for k in RUN_NUMBERS:
        if run[k] is not None:
            finite_number(run[k], f"run.{k}", integer=k == "seed")
    if run["laws"] is None:
        if run["what"] == "compare":
            run["laws"] = ["variant", "traditional"] + (["sigma"] if run["sigma"] else [])
        else:
            run["laws"] = [] if run["what"] == "verify" else ["variant"]
    laws = run["laws"]
    if not isinstance(laws, Sequence) or isinstance(laws, str) or any(x not in LAWS for x in laws):
        raise VatcInputError("run.laws", "an array of " + ", ".join(LAWS), laws)
    if run["what"] == "cosim" and "sigma" in laws:
        raise VatcInputError("run.laws", "variant and/or traditional for cosim", laws)
    if "sigma" in laws and run["sigma"] is None:
        raise VatcInputError("run.sigma", "a number for the sigma law (missing)")
    if run["what"] != "verify" and not laws:
        raise VatcInputError("run.laws", "at least one law", laws)
    parts = run["verify"]
    if not isinstance(parts, Sequence) or any(p not in VERIFY_PARTS for p in parts):
        raise VatcInputError("run.verify", "an array of " + ", ".join(VERIFY_PARTS), parts)
    metrics = run["metrics"]
    if run["what"] != "verify":
        metrics = RUN_METRICS if metrics is None else metrics
        if not isinstance(metrics, Sequence) or any(m not in RUN_METRICS for m in metrics):
            raise VatcInputError("run.metrics", "an array of " + ", ".join(RUN_METRICS), metrics)
    elif metrics is not None and (
        isinstance(metrics, str)
        or not isinstance(metrics, Sequence)
        or not all(isinstance(m, str) for m in metrics)
    ):  # verify: the names filter its columns (verify_columns)
        raise VatcInputError("run.metrics", "an array of metric column names", metrics)
    return RunOptions.from_mapping({**run, "laws": laws, "verify": parts, "metrics": metrics})
