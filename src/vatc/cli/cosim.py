"""``vatc cosim``: the controller and plant FMUs co-simulated through fmpy, traces in rerun.

Exit codes: 0 ok; 1 the run stopped early (an FMU returned fmi2Discard/fmi2Error, a signal
became non-finite, or the run diverged; the traces up to then are written); 2 bad input (one
line on stderr); 130 interrupted (Ctrl-C; the traces up to then are written).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from vatc.cli.render import echo_json, max_speed_line, metrics_table

if TYPE_CHECKING:  # imported lazily below: the CLI starts without casadi/fmpy
    from vatc.cosim.master import CosimResult

EXIT_STOPPED = 1
EXIT_INTERRUPTED = 130


@click.command()
@click.argument("scenario", required=False)
@click.option(
    "--step",
    type=float,
    metavar="H",
    help="Communication step in s (default: the scenario's step).",
)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False),
    help="Write the traces as CSV (the columns of vatc simulate, plus V).",
)
@click.option("--rrd", type=click.Path(dir_okay=False), help="Save a rerun recording (.rrd).")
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
    "--progress/--no-progress",
    default=True,
    show_default=True,
    help="Progress on stderr for runs longer than a second.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def cosim(
    scenario: str | None,
    step: float | None,
    csv_path: str | None,
    rrd: str | None,
    spawn: bool,
    connect: str | None,
    controller: str | None,
    plant: str | None,
    progress: bool,
    as_json: bool,
) -> None:
    """Co-simulate the controller and plant FMUs of SCENARIO (default: paper).

    A fixed-step master at the communication step H: at each t_k the plant's q, dq go to the
    controller, the controller's tau (direct feedthrough) to the plant, then both FMUs step
    by H. The traces (q, q_ref, e, tau, theta_hat and the true theta, lambda, |dq|, V of
    (24)) go to a CSV file and/or rerun (--rrd, --spawn, --connect); a summary table ends.
    """
    from vatc.cosim.compare import record_runs
    from vatc.outputs import output_folder
    from vatc.scenarios import load_scenario
    from vatc.simulation.results import write_csv

    sc = load_scenario(scenario)
    if csv_path is not None:
        output_folder("--csv", csv_path)
    if rrd is not None:  # before the FMUs are built
        output_folder("--rrd", rrd)
    results = record_runs(
        [("", sc)],
        rrd=rrd,
        spawn=spawn,
        connect=connect,
        controller=controller,
        plant=plant,
        step=step,
        progress=progress,
    )
    result = results[""]
    if csv_path is not None:
        write_csv(csv_path, result.csv_columns())
    _report(result, as_json, csv_path, rrd)
    if result.fault is not None:
        code = EXIT_INTERRUPTED if result.fault.status == "interrupted" else EXIT_STOPPED
        click.echo(f"vatc: cosim stopped: {result.fault}", err=True)
        if csv_path or rrd:
            click.echo("vatc: the traces up to then were written", err=True)
        raise SystemExit(code)


def _report(result: CosimResult, as_json: bool, csv_path: str | None, rrd: str | None) -> None:
    metrics = result.metrics()
    fault = result.fault
    data = {
        "scenario": result.scenario.name,
        "step": result.step,
        "steps": result.steps,
        "stepping_time": result.stepping_time,
        "steps_per_second": result.steps_per_second,
        "wall_time": result.wall_time,
        "metrics": metrics,
        "max_speed": result.max_speed(),
        "V_initial": float(result.V[0]) if len(result.V) else None,
        "V_final": float(result.V[-1]) if len(result.V) else None,
        "theta_hat_final": result.theta_hat[-1].tolist() if len(result.time) else None,
        "theta": result.theta.tolist(),
        "fault": None
        if fault is None
        else {
            "time": fault.time,
            "source": fault.source,
            "call": fault.call,
            "status": fault.status,
            "message": fault.message,
            "text": str(fault),
        },
        "controller": result.info.get("controller"),
        "plant": result.info.get("plant"),
        "csv": csv_path,
        "rrd": rrd,
    }
    if as_json:
        echo_json(data)
        return
    t_end = result.time[-1] if len(result.time) else 0.0
    click.echo(
        f"vatc cosim: {result.scenario.name}, H = {result.step * 1e3:g} ms, "
        f"{result.steps} steps to t = {t_end:g} s"
    )
    click.echo(
        f"  stepping {result.stepping_time:.3f} s ({result.steps_per_second:,.0f} steps/s), "
        f"wall {result.wall_time:.2f} s"
    )
    if len(result.time):
        click.echo(metrics_table({"cosim": metrics}))
        click.echo(max_speed_line(result, result.scenario.gamma_bar))
        click.echo(f"V(0) → V(T): {data['V_initial']:.6g} → {data['V_final']:.6g}")
        th = ", ".join(f"{x:.6g}" for x in data["theta_hat_final"])
        truth = ", ".join(f"{x:.6g}" for x in data["theta"])
        click.echo(f"θ̂(T) (true θ): {th} ({truth})")
    for name, path in (("csv", csv_path), ("rrd", rrd)):
        if path:
            click.echo(f"{name}: {path}")
