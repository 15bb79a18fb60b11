"""Run one sweep point and turn it into one result row (what a Dask worker executes).

:func:`run_point` takes a point's payload (plain data: the resolved scenario table and the run
options, :meth:`vatc.sweep.points.Point.payload`) and returns one row: the point's index, hash
and varied values, the kept metrics, ``status`` (``ok``, ``diverged`` or ``error``),
``reason`` (why not ok) and ``wall_time``. It never raises for a bad point: a scenario that
does not validate or a run that fails is a row with its reason.

Per ``run.what``:

- ``simulate``/``compare``: the monolithic CVODES run (:mod:`vatc.simulation.monolithic`) of
  each law in ``run.laws`` (``variant``: the scenario's λ schedule; ``traditional``: λ ≡ 0;
  ``sigma``: σ-modification with ``run.sigma``), with ``run.dq_noise``/``run.seed``; the
  metrics of :mod:`vatc.simulation.metrics` plus ``max_speed`` and ``diverged_at``;
- ``cosim``: the same laws as FMU co-simulations (:func:`vatc.cosim.runs.record_runs`; the
  FMUs are built per point into a temporary folder);
- ``verify``: :func:`vatc.verification.verify_scenario` with the parts in ``run.verify``:
  certified constants (``const.<name>``), the margins of (16)-(18) and of λ1, λ2 > 0
  (``cond.<key>.margin``) and ``holds`` (1.0 if every condition holds, else 0.0).
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Mapping, Sequence
from typing import Any

from vatc.errors import VatcInputError
from vatc.sweep.options import (
    CONDITION_KEYS,
    RUN_METRICS,
    STATUSES,
    RunOptions,
    result_row,
    verify_columns,
)


def run_points(payloads: Sequence[Mapping]) -> list[dict]:
    """The rows of several points, in order (one Dask task: see ``driver.Batching``)."""
    return [run_point(payload) for payload in payloads]


def run_point(payload: Mapping) -> dict:
    """One result row for the point ``payload`` (see the module docstring)."""
    started = time.perf_counter()
    status, reason = "error", ""
    metrics: dict = {}
    try:
        from vatc.scenarios import scenario_from_mapping

        scenario = scenario_from_mapping(payload["scenario"], payload.get("source", "<sweep>"))
        run = RunOptions.from_mapping(payload["run"])
        if run.what == "verify":
            metrics, status, reason = _verify(scenario, run)
        elif run.what == "cosim":
            metrics, status, reason = _cosim(scenario, run)
        else:
            metrics, status, reason = _simulate(scenario, run)
    except VatcInputError as err:
        reason = str(err)
    except Exception as err:  # a point's failure is its row, never the sweep's end
        reason = f"{type(err).__name__}: {err}"[:300]
    return result_row(
        payload["index"],
        payload["hash"],
        payload["values"],
        metrics,
        status=status,
        reason=reason,
        wall_time=time.perf_counter() - started,
        worker=f"{socket.gethostname()}:{os.getpid()}",
    )


def _schedule(law: str, scenario, run: RunOptions):
    from vatc.control.schedules import schedule_for

    return schedule_for(law, scenario.lambda_schedule, run.sigma)


def _law_metrics(law: str, result, keep: Sequence[str]) -> dict:
    values = {**result.metrics(), **result.tail_metrics()}
    values["max_speed"] = result.max_speed()
    values["diverged_at"] = result.diverged_at
    return {f"{law}.{m}": _number(values.get(m)) for m in keep}


def _number(value: Any) -> float | None:
    if value is None or isinstance(value, bool):
        return None if value is None else float(value)
    value = float(value)
    return value if math.isfinite(value) else None


def _outcome(results: Mapping) -> tuple[str, str]:
    diverged = [
        f"{law}: diverged at t = {r.diverged_at:.6g} s: {r.divergence_reason}"
        for law, r in results.items()
        if r.diverged
    ]
    return ("diverged", "; ".join(diverged)) if diverged else ("ok", "")


def _kept(run: RunOptions) -> Sequence[str]:
    """The metrics kept per law (all of them unless ``run.metrics`` names some)."""
    return RUN_METRICS if run.metrics is None else run.metrics


def _simulate(scenario, run: RunOptions) -> tuple[dict, str, str]:
    from vatc.simulation.monolithic import MeasurementNoise, simulate

    std = float(run.dq_noise or 0.0)
    if std < 0:
        raise VatcInputError("run.dq_noise", "a non-negative standard deviation", std)
    noise = MeasurementNoise(std=std, seed=int(run.seed)) if std > 0 else None
    results = {
        law: simulate(
            scenario,
            lambda_schedule=_schedule(law, scenario, run),
            noise=noise,
            rtol=float(run.ode_rtol),
            atol=float(run.ode_atol),
        )
        for law in run.laws
    }
    metrics: dict = {}
    for law, result in results.items():
        metrics.update(_law_metrics(law, result, _kept(run)))
    return (metrics, *_outcome(results))


def _cosim(scenario, run: RunOptions) -> tuple[dict, str, str]:
    from vatc.cosim.runs import record_runs

    runs = [
        (law, scenario.replace(lambda_schedule=_schedule(law, scenario, run))) for law in run.laws
    ]
    step = None if run.step is None else float(run.step)
    results = record_runs(runs, step=step, progress=None)
    metrics: dict = {}
    for law, result in results.items():
        metrics.update(_law_metrics(law, result, _kept(run)))
    return (metrics, *_outcome(results))


def _verify(scenario, run: RunOptions) -> tuple[dict, str, str]:
    from vatc.verification import verify_scenario

    parts = run.verify
    result = verify_scenario(
        scenario, lyapunov="lyapunov" in parts, run="invariance" in parts, progress=None
    )
    values: dict = {"holds": 1.0 if result.holds else 0.0}
    for key in CONDITION_KEYS:
        values[f"cond.{key}.margin"] = _number(result.conditions[key].margin)
    for constant in result.constants.items():
        values[f"const.{constant.name}"] = _number(constant.certified)
    if result.invariance is not None:
        values["invariance.v_max"] = _number(result.invariance.v_max)
        values["invariance.dq_max"] = _number(result.invariance.dq_max)
    if result.lyapunov is not None:
        values["lyapunov.counterexample"] = float(
            any(form.counterexample for form in result.lyapunov.values())
        )
    keep = verify_columns(parts, run.metrics)
    reason = "" if result.holds else "fails: " + ", ".join(result.failed())
    return {c: values.get(c) for c in keep}, "ok", reason


__all__ = ["RUN_METRICS", "STATUSES", "run_point", "verify_columns"]
