"""``vatc cosim``: the controller and plant FMUs co-simulated through fmpy, traces in rerun.

Exit codes: 0 ok; 1 the run stopped early (an FMU returned fmi2Discard/fmi2Error, a signal
became non-finite, or the run diverged; the traces up to then are written, and stderr says
how many rows: a run that stopped before its first row writes no CSV); 2 bad input (one
line on stderr); 130 interrupted (Ctrl-C; the traces up to then are written).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import click

from vatc.cli import options
from vatc.cli.render import echo_json, max_speed_line, metrics_table, run_json, scenario_json

if TYPE_CHECKING:  # imported lazily below: the CLI starts without casadi/fmpy
    from vatc.cosim.master import CosimResult

EXIT_STOPPED = 1
EXIT_INTERRUPTED = 130


@click.command()
@options.scenario_argument
@options.grid_options
@click.option(
    "--order",
    type=click.Choice(["gauss-seidel", "jacobi"]),
    default="gauss-seidel",
    show_default=True,
    help="Exchange order: gauss-seidel (plant -> controller -> tau -> plant, then both step) "
    "or jacobi (both step on the values exchanged at the start of the step, as libcosim and "
    "ECOS do; docs/cosim.md).",
)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the traces as CSV (the columns of vatc simulate, plus V).",
)
@click.option("--rrd", type=click.Path(dir_okay=False), help="Save a rerun recording (.rrd).")
@options.summary_option
@click.option("--spawn", is_flag=True, help="Open a rerun viewer and stream to it.")
@click.option(
    "--connect",
    metavar="URL",
    help="Stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.",
)
@click.option(
    "--controller",
    type=click.Path(dir_okay=False),
    help="Controller FMU to use (with --plant) instead of building one.",
)
@click.option(
    "--plant",
    type=click.Path(dir_okay=False),
    help="Plant FMU to use (with --controller) instead of building one.",
)
@click.option(
    "--certified-bound",
    is_flag=True,
    help="Draw the bound W on V in the traces from the certified constants of vatc verify, "
    "certifying them if the constants cache does not hold them (seconds for the paper's "
    "arm, minutes and GBs for a 7-joint arm) [default: those of the cache if it holds "
    "them, else the μ = 0 bound V(0) + ∫ r, which needs no constant; never a search].",
)
@options.progress_options
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def cosim(
    scenario: str | None,
    overrides: tuple[str, ...],
    step: float | None,
    horizon: float | None,
    order: str,
    csv_path: str | None,
    rrd: str | None,
    summary: str | None,
    spawn: bool,
    connect: str | None,
    controller: str | None,
    plant: str | None,
    certified_bound: bool,
    progress: bool | None,
    quiet: bool,
    as_json: bool,
) -> None:
    """Co-simulate the controller and plant FMUs of SCENARIO (default: paper).

    A fixed-step master at the communication step H: at each t_k the plant's q, dq go to the
    controller, the controller's tau (direct feedthrough) to the plant, then both FMUs step
    by H (--order jacobi: both step on the values of the previous exchange). The traces
    (q, q_ref, e, tau, theta_hat and the true theta, lambda, |dq|, V of (24)) go to a CSV
    file and/or rerun (--rrd, --spawn, --connect); a summary table ends. The traces' bound W
    on V is from the cached certified constants, else the μ = 0 bound, unless
    --certified-bound (a stage line says which).
    """
    from vatc.cosim.runs import record_runs
    from vatc.outputs import output_folder
    from vatc.simulation.results import write_csv

    # --step is the master's communication step (FMUs given with --controller/--plant keep
    # their build); --horizon and --set change the scenario
    sc = options.load(scenario, overrides, horizon=horizon)
    for option, path in (("--csv", csv_path), ("--rrd", rrd), ("--summary", summary)):
        if path is not None:
            output_folder(option, path, create=True)
    bar = options.progress_reporter(progress, quiet, f"vatc cosim {sc.name}")
    results = record_runs(
        [("", sc)],
        rrd=rrd,
        spawn=spawn,
        connect=connect,
        controller=controller,
        plant=plant,
        step=step,
        order=order,
        progress=bar,
        certified_bound=certified_bound,
        note=bar,  # a stage line: on a terminal or with --progress, as the others
        stages=bar,
    )
    bar.done()
    result = results[""]
    rows = len(result.time)
    # a run that stopped before its first row writes no CSV and no summary (docs/errors.md)
    written = [p for p in (csv_path, summary) if p is not None and rows] + ([rrd] if rrd else [])
    if csv_path is not None and rows:
        write_csv(csv_path, result.csv_columns())
    if rows:
        options.write_summary(summary, {"cosim": result.all_metrics()})
    _report(result, as_json, csv_path, rrd, summary, written)
    if result.fault is not None:
        code = EXIT_INTERRUPTED if result.fault.status == "interrupted" else EXIT_STOPPED
        click.echo(f"vatc: cosim stopped: {result.fault}", err=True)
        if csv_path or rrd:
            click.echo(
                f"vatc: {_traces_line(rows, float(result.time[-1]) if rows else 0.0, rrd)}",
                err=True,
            )
        raise SystemExit(code)


def _traces_line(rows: int, end: float, rrd: str | None) -> str:
    """What the partial traces of a stopped run hold, in one line."""
    if not rows:
        return "the run stopped before its first row: no CSV or summary written" + (
            f"; {rrd} holds the run's settings and no rows" if rrd else ""
        )
    noun = "row" if rows == 1 else "rows"
    return f"the traces up to then were written: {rows} {noun}, t = 0 to {end:g} s"


def _report(
    result: CosimResult,
    as_json: bool,
    csv_path: str | None,
    rrd: str | None,
    summary: str | None,
    written: Sequence[str],
) -> None:
    import dataclasses

    metrics = result.all_metrics()
    fault = result.fault
    sc = result.scenario
    run = run_json(
        sc.lambda_schedule.describe(),
        metrics,
        max_speed=result.max_speed(),
        diverged_at=result.diverged_at,
        divergence_reason=result.divergence_reason,
        V_initial=float(result.V[0]) if len(result.V) else None,
        V_final=float(result.V[-1]) if len(result.V) else None,
        theta_hat_final=result.theta_hat[-1].tolist() if len(result.time) else None,
        theta=result.theta.tolist(),
        fault=None if fault is None else {**dataclasses.asdict(fault), "text": str(fault)},
    )
    data = scenario_json(
        sc,
        {"cosim": run},
        communication_step=result.step,
        order=result.order,
        steps=result.steps,
        stepping_time=result.stepping_time,
        steps_per_second=result.steps_per_second,
        wall_time=result.wall_time,
        controller=result.info.get("controller"),
        plant=result.info.get("plant"),
        fmu_cache=result.info.get("fmu_cache"),
        csv=csv_path if csv_path in written else None,
        rrd=rrd,
        summary=summary if summary in written else None,
    )
    if as_json:
        echo_json(data)
        return
    t_end = result.time[-1] if len(result.time) else 0.0
    click.echo(
        f"vatc cosim: {sc.name}, H = {result.step * 1e3:g} ms, {result.order}, "
        f"{result.steps} steps to t = {t_end:g} s"
    )
    click.echo(
        f"  stepping {result.stepping_time:.3f} s ({result.steps_per_second:,.0f} steps/s), "
        f"wall {result.wall_time:.2f} s"
    )
    if len(result.time):
        click.echo(metrics_table({"cosim": metrics}))
        click.echo(max_speed_line(result, sc.gamma_bar))
        click.echo(f"V(0) → V(T): {run['V_initial']:.6g} → {run['V_final']:.6g}")
        th = ", ".join(f"{x:.6g}" for x in run["theta_hat_final"])
        truth = ", ".join(f"{x:.6g}" for x in run["theta"])
        click.echo(f"θ̂(T) (true θ): {th} ({truth})")
    for path in written:
        click.echo(f"wrote {path}")
