"""``vatc simulate`` and ``vatc compare``: the reference closed loop and the paper's comparison.

Exit codes: 0 ok; 1 a run diverged (its records up to the divergence are still printed and
written); 2 bad input (one line on stderr, from :class:`VatcInputError`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import click

from vatc.cli.options import (
    grid_options,
    load,
    progress_options,
    progress_reporter,
    scenario_argument,
    summary_option,
    write_summary,
)
from vatc.cli.render import echo_json, max_speed_line, metrics_table, run_json, scenario_json
from vatc.errors import VatcInputError
from vatc.simulation.tolerances import ODE_ATOL, ODE_RTOL

if TYPE_CHECKING:  # imported lazily below: `vatc --help` loads neither casadi nor fmpy
    from vatc.control import LambdaSchedule
    from vatc.scenarios import Scenario
    from vatc.simulation.monolithic import MeasurementNoise
    from vatc.simulation.results import SimulationResult

EXIT_DIVERGED = 1


def _noise(std: float | None, seed: int) -> MeasurementNoise | None:
    from vatc.simulation.monolithic import MeasurementNoise
    from vatc.validate import number

    if std is None or number(std, "--dq-noise", nonneg=True) == 0:
        return None
    return MeasurementNoise(std=std, seed=seed)


def _run(
    scenario: Scenario,
    schedule: LambdaSchedule,
    label: str,
    *,
    dq_noise: float | None,
    seed: int,
    ode_rtol: float,
    ode_atol: float,
    progress: bool | None,
    quiet: bool,
) -> SimulationResult:
    """One reference run with the options of :func:`_run_options`."""
    from vatc.simulation import monolithic

    noise = _noise(dq_noise, seed)
    bar = progress_reporter(progress, quiet, f"{scenario.name} {label}")
    try:
        return monolithic.simulate(
            scenario,
            lambda_schedule=schedule,
            progress=bar,
            rtol=ode_rtol,
            atol=ode_atol,
            noise=noise,
        )
    finally:
        bar.done()


def _report_divergence(label: str, result: SimulationResult) -> None:
    click.echo(
        f"vatc: {label} diverged at t = {result.diverged_at:.6g} s: {result.divergence_reason}"
        f" (records kept up to t = {result.time[-1]:.6g} s)",
        err=True,
    )


def _run_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--dq-noise, --seed, --ode-rtol, --ode-atol, progress: the keywords of :func:`_run`."""
    options = [
        click.option(
            "--dq-noise",
            type=float,
            default=None,
            metavar="STD",
            help="Gaussian noise (rad/s, std per joint) on the measured q̇, held over each step.",
        ),
        click.option(
            "--seed",
            type=int,
            default=0,
            show_default=True,
            help="Seed of the --dq-noise sequence.",
        ),
        click.option(
            "--ode-rtol",
            type=float,
            default=ODE_RTOL,
            show_default=True,
            help="CVODES relative tolerance.",
        ),
        click.option(
            "--ode-atol",
            type=float,
            default=ODE_ATOL,
            show_default=True,
            help="CVODES absolute tolerance.",
        ),
    ]
    for option in reversed(options):  # as if written top to bottom above the command
        f = option(f)
    return progress_options(f)


def _laws(
    sc: Scenario, names: tuple[str, ...], sigma: float | None = None
) -> dict[str, LambdaSchedule]:
    """{law: its λ schedule} (:func:`vatc.control.schedules.schedule_for`); a bad σ names
    --sigma."""
    from vatc.control.schedules import schedule_for
    from vatc.validate import number

    if sigma is not None:
        sigma = number(sigma, "--sigma", nonneg=True)
    return {law: schedule_for(law, sc.lambda_schedule, sigma) for law in names}


@click.command("simulate")
@scenario_argument
@grid_options
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the run: time, q[i], dq[i], q_ref[i], e[i], tau[i], theta_hat[j].",
)
@summary_option
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@click.option("--traditional", is_flag=True, help="Use the traditional law (λ ≡ 0) instead.")
@click.option("--sigma", type=float, default=None, help="Use σ-modification with this σ instead.")
@_run_options
def simulate(
    scenario: str | None,
    overrides: tuple[str, ...],
    step: float | None,
    horizon: float | None,
    csv_path: str | None,
    summary: str | None,
    as_json: bool,
    traditional: bool,
    sigma: float | None,
    **run_options: Any,
) -> None:
    """Simulate SCENARIO (default: paper) with CVODES and print the tracking metrics.

    The closed loop of the control law (11) and the update law (12) with the scenario's
    λ schedule, on the uniform grid of the scenario's step. Tracking, tail and control
    effort metrics (max |τ_i|, RMS ‖τ‖, ∫‖τ‖²dt). Exit code 1 if the run diverges (the
    records up to then are still written).
    """
    from vatc.outputs import output_folder
    from vatc.simulation.results import write_csv

    sc = load(scenario, overrides, step=step, horizon=horizon)
    for option, path in (("--csv", csv_path), ("--summary", summary)):
        if path:
            output_folder(option, path, create=True)
    if traditional and sigma is not None:
        raise VatcInputError("--traditional/--sigma", "at most one of them", "both")
    law = "traditional" if traditional else "variant" if sigma is None else "sigma"
    schedule = _laws(sc, (law,), sigma)[law]
    label = "scenario" if law == "variant" else law
    result = _run(sc, schedule, label, **run_options)
    if csv_path:
        write_csv(csv_path, result.csv_columns())
    metrics = result.all_metrics()
    write_summary(summary, {label: metrics})
    if as_json:
        run = run_json(
            schedule.describe(),
            metrics,
            max_speed=result.max_speed(),
            diverged_at=result.diverged_at,
            divergence_reason=result.divergence_reason,
        )
        echo_json(scenario_json(sc, {label: run}, csv=csv_path, summary=summary))
    else:
        click.echo(f"scenario {sc.name}: {schedule.describe()}, horizon {sc.horizon:g} s")
        click.echo(metrics_table({label: metrics}))
        click.echo(max_speed_line(result, sc.gamma_bar))
        if csv_path:
            click.echo(f"wrote {csv_path} ({len(result.time)} rows)")
        if summary:
            click.echo(f"wrote {summary} (1 run)")
    if result.diverged:
        _report_divergence(label, result)
        sys.exit(EXIT_DIVERGED)


def print_comparison(
    sc: Scenario, laws: dict[str, LambdaSchedule], metrics: dict[str, dict], what: str = ""
) -> None:
    """The header naming each run's law, then the metrics table (``vatc compare``)."""
    click.echo(f"scenario {sc.name}, horizon {sc.horizon:g} s{what}")
    for key, schedule in laws.items():
        click.echo(f"  {key:12s} {schedule.describe()}")
    click.echo(metrics_table(metrics))


@click.command()
@scenario_argument
@grid_options
@summary_option
@click.option("--json", "as_json", is_flag=True, help="Print the metrics of both laws as JSON.")
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False),
    help="Write Fig. 2 (tracking error) and Fig. 3 (parameter estimate) PNGs into DIR, named "
    "after the scenario.",
    metavar="DIR",
)
@click.option(
    "--sigma",
    type=float,
    default=None,
    help="Also run σ-modification (λ ≡ σ, θ̂ leaking to 0) with this σ.",
)
@_run_options
@click.option(
    "--cosim",
    is_flag=True,
    help="Run both laws as FMU co-simulations (as vatc cosim) instead of the reference "
    "simulation; --plot, --sigma, --dq-noise and the ODE tolerances do not apply.",
)
@click.option(
    "--rrd",
    type=click.Path(dir_okay=False),
    metavar="FILE",
    help="With --cosim: save both runs, side by side, as a rerun recording (.rrd).",
)
@click.option(
    "--order",
    type=click.Choice(["gauss-seidel", "jacobi"]),
    default=None,
    help="With --cosim: the master's exchange order, as vatc cosim --order "
    "[default: gauss-seidel].",
)
@click.option(
    "--certified-bound",
    is_flag=True,
    help="With --cosim: draw the bound W on V in the traces from certified constants, as "
    "vatc cosim --certified-bound [default: as vatc cosim, the cached constants, else the "
    "μ = 0 bound V(0) + ∫ r].",
)
def compare(
    scenario: str | None,
    overrides: tuple[str, ...],
    step: float | None,
    horizon: float | None,
    summary: str | None,
    as_json: bool,
    plot_dir: str | None,
    sigma: float | None,
    cosim: bool,
    rrd: str | None,
    order: str | None,
    certified_bound: bool,
    **run_options: Any,
) -> None:
    """Compare the variant law with the traditional one (λ ≡ 0) on SCENARIO (default: paper).

    Both runs start from the same state; the table gives IAE and ISE of ‖q̃‖, ‖q̃(0)‖ and
    max ‖q̃‖, the settling time to ‖q̃‖ < 0.01 rad, the final ‖q̃‖, the settling time of θ̂
    to within 1% of θ, max |θ̂ − θ|, the last 20% of the run, and the control effort. Exit
    code 1 if a run diverges.
    """
    from vatc.outputs import output_folder

    sc = load(scenario, overrides, step=step, horizon=horizon)
    for option, value in (("--rrd", rrd), ("--order", order)):
        if value and not cosim:
            raise VatcInputError(option, "to be used with --cosim", value)
    if certified_bound and not cosim:
        raise VatcInputError("--certified-bound", "to be used with --cosim")
    if summary:
        output_folder("--summary", summary, create=True)
    if cosim:
        reference_only = {
            "--plot": plot_dir is not None,
            "--sigma": sigma is not None,
            "--dq-noise": run_options.get("dq_noise") is not None,
            "--ode-rtol": run_options.get("ode_rtol") != ODE_RTOL,
            "--ode-atol": run_options.get("ode_atol") != ODE_ATOL,
        }
        for option, given in reference_only.items():
            if given:
                raise VatcInputError(
                    option, "to be used without --cosim (it applies to reference runs)"
                )
        if rrd:
            output_folder("--rrd", rrd, create=True)
        _compare_cosim(
            sc,
            rrd,
            summary,
            as_json,
            run_options["progress"],
            run_options["quiet"],
            order or "gauss-seidel",
            certified_bound,
        )
        return
    if plot_dir:
        from vatc.simulation.plots import figure_paths, require_matplotlib

        require_matplotlib()  # fail before the runs, not after
        figure_paths(sc.name, plot_dir)
    laws = _laws(sc, ("variant", "traditional") + (("sigma",) if sigma is not None else ()), sigma)
    results = {key: _run(sc, schedule, key, **run_options) for key, schedule in laws.items()}
    metrics = {key: r.all_metrics() for key, r in results.items()}
    write_summary(summary, metrics)
    if plot_dir:
        from vatc.simulation.plots import write_figures

        paths = write_figures(results, plot_dir)
    if as_json:
        runs = {
            key: run_json(
                laws[key].describe(),
                m,
                max_speed=results[key].max_speed(),
                diverged_at=results[key].diverged_at,
                divergence_reason=results[key].divergence_reason,
            )
            for key, m in metrics.items()
        }
        plots = [str(p) for p in paths] if plot_dir else None
        echo_json(scenario_json(sc, runs, plots=plots, summary=summary))
    else:
        print_comparison(sc, laws, metrics)
        speeds = ", ".join(f"{k} {r.max_speed():.4g}" for k, r in results.items())
        click.echo(f"max ‖q̇‖ [rad/s]: {speeds} (γ̄ = {sc.gamma_bar:g})")
        if plot_dir:
            for path in paths:
                click.echo(f"wrote {path}")
        if summary:
            click.echo(f"wrote {summary} ({len(metrics)} runs)")
    diverged = [k for k, r in results.items() if r.diverged]
    for key in diverged:
        _report_divergence(key, results[key])
    if diverged:
        sys.exit(EXIT_DIVERGED)


def _compare_cosim(
    sc: Scenario,
    rrd: str | None,
    summary: str | None,
    as_json: bool,
    progress: bool | None,
    quiet: bool,
    order: str,
    certified_bound: bool = False,
) -> None:
    """``compare --cosim``: both laws as FMU co-simulations; exit 1 if one stopped early.
    ``certified_bound``: the traces' W from certified constants (as ``vatc cosim``)."""
    from vatc.cosim.runs import TRADITIONAL, VARIANT, compare_cosim

    bar = progress_reporter(progress, quiet, f"{sc.name} cosim")
    report = compare_cosim(
        sc,
        rrd=rrd,
        spawn=False,
        connect=None,
        order=order,
        progress=bar,
        certified_bound=certified_bound,
        note=bar,
        stages=bar,
    )
    laws = _laws(sc, (VARIANT, TRADITIONAL))
    metrics = {
        key: {k: v for k, v in m.items() if k not in ("diverged_at", "max_speed")}
        for key, m in report.items()
    }
    write_summary(summary, metrics)
    if as_json:
        runs = {
            key: run_json(
                laws[key].describe(),
                metrics[key],
                max_speed=m.get("max_speed"),
                diverged_at=m.get("diverged_at"),
            )
            for key, m in report.items()
        }
        echo_json(scenario_json(sc, runs, cosim=True, rrd=rrd, summary=summary))
    else:
        print_comparison(sc, laws, report, f", FMU co-simulation ({order} order)")
        if rrd:
            click.echo(f"wrote {rrd} (both runs, side by side)")
        if summary:
            click.echo(f"wrote {summary} ({len(metrics)} runs)")
    stopped = [key for key, m in report.items() if m.get("diverged_at") is not None]
    for key in stopped:
        click.echo(f"{key}: stopped early at t = {report[key]['diverged_at']:.6g} s", err=True)
    if stopped:
        sys.exit(EXIT_DIVERGED)
