"""``vatc simulate`` and ``vatc compare``: the reference closed loop and the paper's comparison.

Exit codes: 0 ok; 1 a run diverged (its records up to the divergence are still printed and
written); 2 bad input (one line on stderr, from :class:`VatcInputError`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import click

from vatc.cli.render import Progress, echo_json, max_speed_line, metrics_table
from vatc.errors import VatcInputError

if TYPE_CHECKING:  # imported lazily below: `vatc --help` loads neither casadi nor fmpy
    from vatc.control import LambdaSchedule
    from vatc.scenarios import Scenario
    from vatc.simulation.reference import MeasurementNoise
    from vatc.simulation.results import SimulationResult

# CVODES tolerances of the reference run (vatc.simulation.reference.RTOL, ATOL)
RTOL = 1e-10
ATOL = 1e-10

EXIT_DIVERGED = 1


def _noise(std: float | None, seed: int) -> MeasurementNoise | None:
    from vatc.simulation.reference import MeasurementNoise

    if std is None or std == 0:
        return None
    if std < 0:
        raise VatcInputError("--dq-noise", "a non-negative standard deviation in rad/s", std)
    return MeasurementNoise(std=std, seed=seed)


def _run(
    scenario: Scenario,
    schedule: LambdaSchedule,
    label: str,
    *,
    dq_noise: float | None,
    seed: int,
    rtol: float,
    atol: float,
    progress: bool | None,
) -> SimulationResult:
    """One reference run with the options of :func:`_run_options`."""
    from vatc.simulation import reference

    noise = _noise(dq_noise, seed)
    bar = Progress(progress, f"{scenario.name} {label}")
    try:
        return reference.simulate(
            scenario, lambda_schedule=schedule, progress=bar, rtol=rtol, atol=atol, noise=noise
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
    """--dq-noise, --seed, --rtol, --atol, --progress: the keywords of :func:`_run`."""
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
            "--rtol", type=float, default=RTOL, show_default=True, help="CVODES relative tolerance."
        ),
        click.option(
            "--atol", type=float, default=ATOL, show_default=True, help="CVODES absolute tolerance."
        ),
        click.option(
            "--progress/--no-progress",
            default=None,
            help="Show progress on stderr [default: only when stderr is a terminal].",
        ),
    ]
    for option in reversed(options):  # as if written top to bottom above the command
        f = option(f)
    return f


@click.command("simulate")
@click.argument("scenario", required=False)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the run: time, q[i], dq[i], q_ref[i], e[i], tau[i], theta_hat[j].",
)
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@click.option("--traditional", is_flag=True, help="Use the traditional law (λ ≡ 0) instead.")
@click.option("--sigma", type=float, default=None, help="Use σ-modification with this σ instead.")
@_run_options
def simulate(
    scenario: str | None,
    csv_path: str | None,
    as_json: bool,
    traditional: bool,
    sigma: float | None,
    **run_options: Any,
) -> None:
    """Simulate SCENARIO (default: paper) with CVODES and print the tracking metrics.

    The closed loop of the control law (11) and the update law (12) with the scenario's
    λ schedule, on the uniform grid of the scenario's step. Exit code 1 if the run
    diverges (the records up to then are still written).
    """
    from vatc.control import LambdaSchedule
    from vatc.outputs import output_folder
    from vatc.scenarios import load_scenario
    from vatc.simulation.results import write_csv

    sc = load_scenario(scenario)
    if csv_path:
        output_folder("--csv", csv_path)
    if traditional and sigma is not None:
        raise VatcInputError("--traditional/--sigma", "at most one of them", "both")
    if traditional:
        schedule, label = LambdaSchedule.none(), "traditional"
    elif sigma is not None:
        schedule, label = LambdaSchedule.sigma(sigma), "sigma"
    else:
        schedule, label = sc.lambda_schedule, "scenario"
    result = _run(sc, schedule, label, **run_options)
    if csv_path:
        write_csv(csv_path, result.csv_columns())
    metrics = result.metrics()
    tail = result.tail_metrics()
    if as_json:
        echo_json(
            {
                "scenario": sc.name,
                "law": schedule.describe(),
                "metrics": metrics,
                "tail": tail,
                "max_speed": result.max_speed(),
                "gamma_bar": sc.gamma_bar,
                "diverged_at": result.diverged_at,
                "divergence_reason": result.divergence_reason,
            }
        )
    else:
        click.echo(f"scenario {sc.name}: {schedule.describe()}, horizon {sc.horizon:g} s")
        click.echo(metrics_table({label: {**metrics, **tail}}))
        click.echo(max_speed_line(result, sc.gamma_bar))
        if csv_path:
            click.echo(f"wrote {csv_path} ({len(result.time)} rows)")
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
@click.argument("scenario", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the metrics of both laws as JSON.")
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False),
    help="Write Fig. 2 (tracking error) and Fig. 3 (parameter estimate) PNGs into DIR.",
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
    "simulation; --plot, --sigma, --dq-noise and the tolerances do not apply.",
)
@click.option(
    "--rrd",
    type=click.Path(dir_okay=False),
    metavar="FILE",
    help="With --cosim: save both runs, side by side, as a rerun recording (.rrd).",
)
def compare(
    scenario: str | None,
    as_json: bool,
    plot_dir: str | None,
    sigma: float | None,
    cosim: bool,
    rrd: str | None,
    **run_options: Any,
) -> None:
    """Compare the variant law with the traditional one (λ ≡ 0) on SCENARIO (default: paper).

    Both runs start from the same state; the table gives IAE and ISE of ‖q̃‖, max ‖q̃‖, the
    settling time to ‖q̃‖ < 0.01 rad, the final ‖q̃‖, the settling time of θ̂ to within 1% of
    θ and max |θ̂ − θ|. Exit code 1 if a run diverges.
    """
    from vatc.control import LambdaSchedule
    from vatc.scenarios import load_scenario

    sc = load_scenario(scenario)
    if rrd and not cosim:
        raise VatcInputError("--rrd", "to be used with --cosim", rrd)
    if cosim:
        reference_only = {
            "--plot": plot_dir is not None,
            "--sigma": sigma is not None,
            "--dq-noise": run_options.get("dq_noise") is not None,
            "--rtol": run_options.get("rtol") != RTOL,
            "--atol": run_options.get("atol") != ATOL,
        }
        for option, given in reference_only.items():
            if given:
                raise VatcInputError(
                    option, "to be used without --cosim (it applies to reference runs)"
                )
        _compare_cosim(sc, rrd, as_json)
        return
    if plot_dir:
        from vatc.simulation.plots import figure_paths, require_matplotlib

        require_matplotlib()  # fail before the runs, not after
        figure_paths(sc.name, plot_dir)
    laws = {"variant": sc.lambda_schedule, "traditional": LambdaSchedule.none()}
    if sigma is not None:
        laws["sigma"] = LambdaSchedule.sigma(sigma)
    results = {key: _run(sc, schedule, key, **run_options) for key, schedule in laws.items()}
    metrics = {key: {**r.metrics(), **r.tail_metrics()} for key, r in results.items()}
    if plot_dir:
        from vatc.simulation.plots import write_figures

        paths = write_figures(results, plot_dir)
    if as_json:
        out = {
            key: {
                **m,
                "max_speed": results[key].max_speed(),
                "diverged_at": results[key].diverged_at,
            }
            for key, m in metrics.items()
        }
        echo_json(out)
    else:
        print_comparison(sc, laws, metrics)
        speeds = ", ".join(f"{k} {r.max_speed():.4g}" for k, r in results.items())
        click.echo(f"max ‖q̇‖ [rad/s]: {speeds} (γ̄ = {sc.gamma_bar:g})")
        if plot_dir:
            for path in paths:
                click.echo(f"wrote {path}")
    diverged = [k for k, r in results.items() if r.diverged]
    for key in diverged:
        _report_divergence(key, results[key])
    if diverged:
        sys.exit(EXIT_DIVERGED)


def _compare_cosim(sc: Scenario, rrd: str | None, as_json: bool) -> None:
    """``compare --cosim``: both laws as FMU co-simulations; exit 1 if one stopped early."""
    from vatc.control import LambdaSchedule
    from vatc.cosim.compare import TRADITIONAL, VARIANT, compare_cosim
    from vatc.outputs import output_folder

    if rrd is not None:  # before the FMUs are built
        output_folder("--rrd", rrd)
    report = compare_cosim(sc, rrd=rrd, spawn=False, connect=None)
    if as_json:
        echo_json(report)
    else:
        laws = {VARIANT: sc.lambda_schedule, TRADITIONAL: LambdaSchedule.none()}
        print_comparison(sc, laws, report, ", FMU co-simulation")
    stopped = [key for key, m in report.items() if m.get("diverged_at") is not None]
    for key in stopped:
        click.echo(f"{key}: stopped early at t = {report[key]['diverged_at']:.6g} s", err=True)
    if stopped:
        sys.exit(EXIT_DIVERGED)
