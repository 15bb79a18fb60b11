"""Runs of the master with their traces: one law (``vatc cosim``) or both (``vatc compare``).

:func:`record_runs` co-simulates one or more (label, scenario) pairs over one FMU build and
puts every run into one rerun recording, side by side (entity paths ``/<label>/...``, a
blueprint column per run). Live sinks (``--spawn``, ``--connect``) get the traces chunk by
chunk while the loop runs; a file sink gets them in one batch per run at the end.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vatc.control import LambdaSchedule
from vatc.cosim import traces
from vatc.cosim.master import CosimResult, Master
from vatc.errors import VatcInputError
from vatc.scenarios import Scenario

VARIANT = "variant"
TRADITIONAL = "traditional"


def record_runs(
    runs: Sequence[tuple[str, Scenario]],
    *,
    rrd: str | Path | None = None,
    spawn: bool = False,
    connect: str | None = None,
    controller: str | Path | None = None,
    plant: str | Path | None = None,
    step: float | None = None,
    progress: bool = True,
    build_scenario: Scenario | None = None,
) -> dict[str, CosimResult]:
    """Co-simulate each (label, scenario) of ``runs``; traces to the sinks asked for.

    The FMUs are built once (from ``build_scenario``, default the first run's) in a temporary
    folder unless both ``controller`` and ``plant`` are given; each run sets its scenario's
    parameters into them. A label of ``""`` logs at the root (a single run). A run that stops
    early (FMU fault, non-finite signal, divergence, Ctrl-C) keeps its traces; Ctrl-C skips
    the remaining runs.
    """
    if (controller is None) != (plant is None):
        given = "--controller" if plant is None else "--plant"
        raise VatcInputError("--controller/--plant", "both FMUs or neither", f"only {given}")
    first = runs[0][1]
    results: dict[str, CosimResult] = {}
    built = controller is None
    with tempfile.TemporaryDirectory(prefix="vatc-fmus-") as tmp:
        if built:
            from vatc.fmu_build import build_fmus

            paths = build_fmus(build_scenario or first, Path(tmp))
            controller, plant = paths.controller, paths.plant
        masters = []
        try:
            # Load (and so check) every FMU before the recording is opened or anything runs.
            for _, scenario in runs:
                masters.append(Master(scenario, controller, plant, step=step))
            model = masters[0].model
            labels = [label for label, _ in runs]
            spatial = traces.is_spatial(model)
            bp = traces.blueprint(labels, model.n, traces.reach(model), spatial=spatial)
            with traces.Recording(rrd=rrd, spawn=spawn, connect=connect, blueprint=bp) as rec:
                for (label, scenario), master in zip(runs, masters, strict=True):
                    result = _run_one(rec, label, scenario, master, progress)
                    results[label] = result
                    if result.fault is not None and result.fault.status == "interrupted":
                        break
        finally:
            for master in masters:
                master.close()
    if built:  # the temporary FMUs are gone: report no paths that do not exist
        for result in results.values():
            result.info.update(controller=None, plant=None)
    return results


def _run_one(
    rec: traces.Recording, label: str, scenario: Scenario, master: Master, progress: bool
) -> CosimResult:
    sent = 0

    def live(partial: CosimResult, k0: int, k1: int) -> None:
        nonlocal sent
        rec.send(label, partial, master.model, scenario.gamma_bar)
        sent = k1

    result = master.run(progress=progress, on_chunk=live if rec.live else None)
    rec.send(label, result.rows(sent), master.model, scenario.gamma_bar)  # the rows not sent
    if result.fault is not None:
        rec.event(label, result.fault.time, str(result.fault))
    return result


def traditional(scenario: Scenario) -> Scenario:
    """The same scenario with λ ≡ 0: the traditional adaptive law (Remark 1)."""
    return scenario.replace(lambda_schedule=LambdaSchedule.none())


def summary(result: CosimResult) -> dict:
    """The compare metrics (tracking_metrics) of a run, with ``diverged_at`` (None if whole)."""
    return {**result.metrics(), "diverged_at": result.diverged_at}


def compare_cosim(
    scenario: Scenario,
    rrd: Path | str | None = None,
    spawn: bool = False,
    connect: str | None = None,
    **options: Any,
) -> dict[str, dict]:
    """The variant law of ``scenario`` and the traditional one (λ ≡ 0) as co-simulations.

    One FMU build, two runs, one recording with ``/variant/...`` and ``/traditional/...``
    side by side; ``options`` are the other keywords of :func:`record_runs` (``step``,
    ``controller``, ``plant``, ``progress``). Returns ``{"variant": metrics, "traditional":
    metrics}`` with the keys of :func:`vatc.simulation.metrics.tracking_metrics` plus
    ``diverged_at`` (the time a run stopped early, else None).
    """
    runs = [(VARIANT, scenario), (TRADITIONAL, traditional(scenario))]
    results = record_runs(runs, rrd=rrd, spawn=spawn, connect=connect, **options)
    return {label: summary(result) for label, result in results.items()}
