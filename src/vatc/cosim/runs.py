"""Runs of the master with their traces: one law (``vatc cosim``) or both (``vatc compare``).

:func:`record_runs` co-simulates one or more (label, scenario) pairs over one FMU build and
puts every run into one rerun recording, side by side (entity paths ``/<label>/...``, a
blueprint column per run). Live sinks (``--spawn``, ``--connect``) get the traces chunk by
chunk while the loop runs; a file sink gets them in one batch per run at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vatc import memory
from vatc.control.schedules import schedule_for
from vatc.cosim import bound, traces
from vatc.cosim.master import GAUSS_SEIDEL, CosimResult, Master, scenario_parameters
from vatc.errors import VatcInputError
from vatc.scenarios import Scenario

if TYPE_CHECKING:
    from rerun.blueprint import Blueprint

    from vatc.model import ManipulatorModel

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
    order: str = GAUSS_SEIDEL,
    progress: Callable[[float, float], None] | None = None,
    command: str = "vatc cosim",
    certified_bound: bool = False,
    note: Callable[[str], None] | None = None,
    stages: Callable[[str], None] | None = None,
) -> dict[str, CosimResult]:
    """Co-simulate each (label, scenario) of ``runs``; traces to the sinks asked for.

    Unless both ``controller`` and ``plant`` are given, the FMUs are those of the first run's
    scenario from the FMU cache (:mod:`vatc.fmu_build.cache`: built on the first use of a
    model structure, reused after); each run sets its scenario's
    parameters into them. A label of ``""`` logs at the root (a single run). A run that stops
    early (FMU fault, non-finite signal, divergence, Ctrl-C) keeps its traces; Ctrl-C skips
    the remaining runs. The recording is named ``<command> <scenario>`` and carries the
    scenario, the runs' settings and their metrics as properties (:mod:`vatc.cosim.traces`).
    The traces' bound W (:mod:`vatc.cosim.bound`) is from the certified constants of the
    constants cache if it holds them, else the μ = 0 bound, unless ``certified_bound``: then
    the verification constants are certified first (minutes for a 7-joint arm), with a line
    per constant to ``stages``; ``note`` gets one line saying which W it is once the options
    are checked, and so does the ``run`` property ``bound``.
    """
    if (controller is None) != (plant is None):
        given = "--controller" if plant is None else "--plant"
        raise VatcInputError("--controller/--plant", "both FMUs or neither", f"only {given}")
    first = runs[0][1]
    memory.require_cosim(  # the option --step, else the scenario's key
        first.model.n,
        first.model.n_theta,
        first.horizon,
        step or first.step,
        len(runs),
        *(("--step", None) if step else first.grid_origin()),
    )
    if spawn:
        traces.require_display()  # before anything is built or run
    sinks = bool(rrd or spawn or connect)
    if sinks and note is not None:
        note(bound.announcement(certified_bound, first))
    results: dict[str, CosimResult] = {}
    cache = None
    if controller is None:
        controller, plant, cache = _fmus_of(first)
    assert controller is not None and plant is not None  # both given, or both from the cache
    masters = []
    label = None  # which W the traces hold
    if sinks:
        if certified_bound:  # before any run: the certification is the long part
            for _, scenario in runs:  # once per arm and reference (cached)
                bound.certified_constants(scenario, progress=stages)
        label = bound.bound_terms(first, certified_bound).label
    try:
        # Load (and so check) every FMU before the recording is opened or anything runs.
        for _, scenario in runs:
            masters.append(Master(scenario, controller, plant, step=step, order=order))
        bp = _blueprint(runs, masters[0].model)
        recording = traces.Recording(
            rrd=rrd,
            spawn=spawn,
            connect=connect,
            blueprint=bp,
            name=f"{command} {first.name}",
            properties=_properties(runs, masters[0], label),
            certified_bound=certified_bound,
        )
        with recording as rec:
            for (label, scenario), master in zip(runs, masters, strict=True):
                result = _run_one(rec, label, scenario, master, progress)
                results[label] = result
                if result.fault is not None and result.fault.status == "interrupted":
                    break
            rec.property("metrics", _tagged({k: summary(r) for k, r in results.items()}))
    finally:
        for master in masters:
            master.close()
    if cache is not None:
        for result in results.values():
            result.info["fmu_cache"] = cache
    return results


def _blueprint(runs: Sequence[tuple[str, Scenario]], model: ManipulatorModel) -> Blueprint:
    """The recording's layout: one column per run, the 2D arm's view fitted to the first
    run's reference poses, the time axes to its horizon, λ ≡ 0 said for the runs without λ."""
    first = runs[0][1]
    spatial = traces.is_spatial(model)
    return traces.blueprint(
        [label for label, _ in runs],
        model.n,
        traces.reach(model),
        spatial=spatial,
        bounds=None
        if spatial
        else traces.view_bounds(model, first.trajectory, first.horizon, first.q0),
        horizon=first.horizon,
        lambda_zero=[label for label, s in runs if s.lambda_schedule.kind == "none"],
    )


def _tagged(per_run: dict[str, dict]) -> dict:
    """{label: {key: value}} as one flat dict (``label_key``; plain keys for one run)."""
    return {
        f"{label}_{key}" if label else key: value
        for label, values in per_run.items()
        for key, value in values.items()
    }


def _properties(
    runs: Sequence[tuple[str, Scenario]], master: Master, bound_label: str | None
) -> dict[str, dict]:
    """The recording's ``scenario`` and ``run`` properties (``bound``: which W, if traced)."""
    from vatc.scenarios import scenario_text

    sc = runs[0][1]
    try:
        toml = scenario_text(sc.source or sc.name)[1]
    except Exception:  # a scenario built in code, or its file gone: no text to store
        toml = None
    run = {
        "step": master.step,
        "order": master.order,
        "horizon": sc.horizon,
        "kp": sc.kp,
        "kv": sc.kv,
        "alpha": sc.alpha,
        "gamma": list(sc.gamma),
        "gamma_bar": sc.gamma_bar,
        **_tagged({label: {"law": s.lambda_schedule.describe()} for label, s in runs}),
    }
    if bound_label is not None:
        run["bound"] = bound_label
    return {"scenario": {"name": sc.name, "source": sc.source, "toml": toml}, "run": run}


def _fmus_of(scenario: Scenario) -> tuple[Path, Path, str]:
    """(controller, plant, "hit" | "built"): the scenario's FMUs from the FMU cache."""
    from vatc.fmu_build.cache import ROLES, cached_fmus

    settable = {role: set(scenario_parameters(scenario, role)) for role in ROLES}
    paths, built = cached_fmus(scenario, settable)
    return paths["controller"], paths["plant"], "built" if built else "hit"


def _run_one(
    rec: traces.Recording,
    label: str,
    scenario: Scenario,
    master: Master,
    progress: Callable[[float, float], None] | None,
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
    return scenario.replace(lambda_schedule=schedule_for(TRADITIONAL, scenario.lambda_schedule))


def summary(result: CosimResult) -> dict:
    """The metrics of a run (tracking, tail, effort: ``all_metrics``), with ``max_speed`` and
    ``diverged_at`` (None if whole)."""
    return {
        **result.all_metrics(),
        "max_speed": result.max_speed(),
        "diverged_at": result.diverged_at,
    }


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
    ``order``, ``controller``, ``plant``, ``progress``, ``certified_bound``, ``note``,
    ``stages``). Returns ``{"variant": metrics,
    "traditional": metrics}`` with the keys of :func:`vatc.simulation.metrics.tracking_metrics` plus
    ``diverged_at`` (the time a run stopped early, else None).
    """
    runs = [(VARIANT, scenario), (TRADITIONAL, traditional(scenario))]
    options.setdefault("command", "vatc compare --cosim")
    results = record_runs(runs, rrd=rrd, spawn=spawn, connect=connect, **options)
    return {label: summary(result) for label, result in results.items()}
