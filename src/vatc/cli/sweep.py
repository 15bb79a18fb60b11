"""``vatc sweep``: parameter studies and Monte-Carlo runs on Dask; ``list``; ``report``.

``vatc sweep SPEC`` runs the sweep spec SPEC (a shipped name or a TOML file) on a Dask
LocalCluster bound to 127.0.0.1, or on the scheduler given with ``--scheduler``; results go
to ``--out DIR`` as Parquet parts. Exit codes: 0 every point ran (diverged points included:
they are results); 1 some points are ``error`` rows; 2 bad input; 130 on Ctrl-C, 143 on
SIGTERM (the finished points are written first: run again with ``--resume``). Both signals
come through :mod:`vatc.interrupts`, as for every command: raised at a safe point (never
inside a finalizer such as Dask's ``Future.__del__``, where it would be dropped).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import click

from vatc.cli.options import check_cluster, cluster_options
from vatc.cli.render import echo_json
from vatc.errors import Interrupted, VatcInputError

EXIT_POINT_ERRORS = 1
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class _SweepGroup(click.Group):
    """``vatc sweep SPEC ...`` runs SPEC: an argument that is no subcommand means ``run``."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


@click.group(cls=_SweepGroup)
def sweep() -> None:
    """Run a parameter study or Monte-Carlo sweep: vatc sweep SPEC [options].

    SPEC is a shipped sweep (vatc sweep list) or a TOML file (docs/sweeps.md). Points run on
    a Dask LocalCluster on 127.0.0.1 (--workers N processes) or on an existing scheduler
    (--scheduler tcp://HOST:PORT); one row per point goes to --out DIR as Parquet.
    """


@sweep.command("run")
@click.argument("spec")
@cluster_options("LocalCluster worker processes [default: one per CPU].")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default=None,
    metavar="DIR",
    help="Output folder [default: sweeps/<spec name>].",
)
@click.option("--resume", is_flag=True, help="Skip the points already in DIR.")
@click.option("--csv", "csv", is_flag=True, help="Also write DIR/results.csv at the end.")
@click.option("--plot", is_flag=True, help="Write the report (figures, report.md) at the end.")
@click.option("--dashboard/--no-dashboard", default=True, help="Dask dashboard (needs bokeh).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option(
    "--progress/--no-progress",
    default=None,
    help="Show progress on stderr [default: only when stderr is a terminal].",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress and no stage lines.")
def run(
    spec: str,
    scheduler: str | None,
    workers: int | None,
    out: str | None,
    resume: bool,
    csv: bool,
    plot: bool,
    dashboard: bool,
    as_json: bool,
    progress: bool | None,
    quiet: bool,
) -> None:
    """Run the sweep SPEC (a shipped name or a TOML file)."""
    from vatc.sweep.driver import output_folder_default, run_sweep
    from vatc.sweep.spec import load_spec

    sweep_spec = load_spec(spec)
    check_cluster(scheduler, workers)
    if plot:
        from vatc.simulation.plots import require_matplotlib

        require_matplotlib()
    folder = out or str(output_folder_default(sweep_spec))
    reporter = _Reporter(sweep_spec.name, False if quiet else progress, quiet=quiet)
    try:
        summary = run_sweep(
            sweep_spec,
            folder,
            scheduler=scheduler,
            workers=workers,
            resume=resume,
            dashboard=dashboard,
            progress=reporter,
        )
    except KeyboardInterrupt as err:  # vatc.interrupts' Interrupted, or a bare Ctrl-C
        reporter.done()
        terminated = isinstance(err, Interrupted) and err.exit_code == EXIT_TERMINATED
        what = "terminated" if terminated else "interrupted"
        click.echo(f"vatc: {what}; finished points are in {folder} (--resume)", err=True)
        sys.exit(EXIT_TERMINATED if terminated else EXIT_INTERRUPTED)
    except OSError as err:
        raise VatcInputError("--scheduler", "a reachable Dask scheduler", str(err)) from None
    reporter.done()
    outputs = _finish(folder, csv, plot)
    data = {
        "spec": sweep_spec.name,
        "out": folder,
        "points": summary.points,
        "skipped": summary.skipped,
        "ran": summary.ran,
        **summary.counts,
        "seconds": summary.seconds,
        "points_per_second": summary.rate,
        "workers": summary.workers,
        "scheduler": summary.address,
        "dashboard": summary.dashboard,
        "outputs": outputs,
    }
    if as_json:
        echo_json(data)
    else:
        c = summary.counts
        click.echo(
            f"sweep {sweep_spec.name}: {summary.ran} points run, {summary.skipped} already done; "
            f"{c['ok']} ok, {c['diverged']} diverged, {c['error']} errors "
            f"in {summary.seconds:.1f} s ({summary.rate:.2f} points/s, {summary.workers} workers)"
        )
        click.echo(f"results in {folder}")
        for path in outputs:
            click.echo(f"wrote {path}")
    if summary.counts["error"]:
        sys.exit(EXIT_POINT_ERRORS)


def _finish(folder: str, csv: bool, plot: bool) -> list[str]:
    from pathlib import Path

    from vatc.sweep.results import read_results, write_csv

    outputs = []
    if csv:
        write_csv(read_results(folder), Path(folder) / "results.csv")
        outputs.append(str(Path(folder) / "results.csv"))
    if plot:
        from vatc.sweep.report import write_report

        outputs += [str(p) for p in write_report(folder)]
    return outputs


class _Reporter:
    """Progress of a sweep on stderr (a live line on a terminal, else a line every 5 s)."""

    def __init__(self, name: str, enabled: bool | None, *, quiet: bool = False) -> None:
        self.name = name
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.enabled = self.tty if enabled is None else enabled
        self._last = 0.0
        self._live = False

    def __call__(self, summary: Any, message: str) -> None:
        if message == "started":
            if self.quiet:
                return
            where = f"scheduler {summary.address}, {summary.workers} workers"
            click.echo(f"sweep {self.name}: {summary.points} points on {where}", err=True)
            if summary.dashboard:
                click.echo(f"dashboard: {summary.dashboard}", err=True)
            return
        if not self.enabled:
            return
        now = time.monotonic()
        done = summary.ran + summary.skipped
        final = done >= summary.points
        if not final and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        c = summary.counts
        line = (
            f"{self.name}: {done}/{summary.points} points ({c['diverged']} diverged, "
            f"{c['error']} errors), {summary.rate:.1f} points/s"
        )
        if self.tty:
            sys.stderr.write("\r\033[K" + line)
            self._live = True
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def done(self) -> None:
        if self._live:
            sys.stderr.write("\n")
            self._live = False


@sweep.command("list")
def list_specs() -> None:
    """List the sweep specs shipped with vatc."""
    from vatc.sweep.spec import load_spec, shipped_names

    names = shipped_names()
    width = max(map(len, names)) + 2
    for name in names:
        spec = load_spec(name)
        click.echo(f"{name:{width}s}{spec.size:>6d} points  {spec.description}")


@sweep.command("show")
@click.argument("spec")
def show(spec: str) -> None:
    """Print sweep SPEC (a shipped name or a path) as TOML, to copy and edit."""
    from vatc.sweep.spec import load_spec

    click.echo(load_spec(spec).text, nl=False)


@sweep.command("report")
@click.argument("folder", metavar="DIR", type=click.Path(file_okay=False))
@click.option("--csv", "csv", is_flag=True, help="Also write DIR/results.csv.")
def report(folder: str, csv: bool) -> None:
    """Write the figures and report.md of the sweep results in DIR, and print the table."""
    from vatc.simulation.plots import require_matplotlib

    require_matplotlib()
    for path in _finish(folder, csv, True):
        click.echo(f"wrote {path}")
    from pathlib import Path

    click.echo(Path(folder, "report.md").read_text(encoding="utf-8"), nl=False)
