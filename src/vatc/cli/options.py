"""The options every command shares, written once: the scenario and ``--set``, the run grid
(``--step``, ``--horizon``), progress (``--progress/--no-progress``, ``-q/--quiet``).

One convention per idea:

- ``SCENARIO`` is a shipped name or a TOML path; ``--set KEY=VALUE`` (repeatable) changes
  any key of it before validation (dotted TOML key, ``[i]`` indexes an array from 1, TOML
  value); a bad one names ``--set``.
- ``--step H`` and ``--horizon T`` on every command that runs the loop: the communication
  step (output grid, FMU step) and the length of the run, in seconds.
- progress goes to stderr, by default only when stderr is a terminal; ``--progress`` and
  ``--no-progress`` force it; ``-q/--quiet`` prints neither progress nor stage lines.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import click

from vatc.cli.render import Progress

if TYPE_CHECKING:
    from vatc.scenarios import Scenario

F = Callable[..., Any]


def _stack(f: F, options: Sequence[Callable[[F], F]]) -> F:
    for option in reversed(options):  # as if written top to bottom above the command
        f = option(f)
    return f


def scenario_argument(f: F) -> F:
    """``[SCENARIO]`` and ``--set KEY=VALUE`` (parameters ``scenario``, ``overrides``)."""
    return _stack(
        f,
        [
            click.argument("scenario", required=False),
            click.option(
                "--set",
                "overrides",
                multiple=True,
                metavar="KEY=VALUE",
                help="Change a key of the scenario, e.g. --set gains.kp=200 (dotted TOML key, "
                "TOML value; repeatable). [i] sets one element of an array, counted from 1 as "
                "the links are: --set 'model.links[2].m=12' (the mass m2), "
                "--set 'initial.q[1]=0.3'.",
            ),
        ],
    )


def _seconds(name: str, metavar: str, help: str) -> Callable[[F], F]:
    return click.option(name, type=float, metavar=metavar, help=help)


def grid_options(f: F) -> F:
    """``--step H`` and ``--horizon T`` (parameters ``step``, ``horizon``)."""
    return _stack(
        f,
        [
            _seconds(
                "--step",
                "H",
                "Communication step in s (output grid, FMU step) [default: the scenario's].",
            ),
            _seconds("--horizon", "T", "Length of the run in s [default: the scenario's]."),
        ],
    )


def progress_options(f: F) -> F:
    """``--progress/--no-progress`` and ``-q/--quiet`` (parameters ``progress``, ``quiet``)."""
    return _stack(
        f,
        [
            click.option(
                "--progress/--no-progress",
                default=None,
                help="Show progress on stderr [default: only when stderr is a terminal].",
            ),
            click.option(
                "--quiet", "-q", is_flag=True, help="No progress and no stage lines on stderr."
            ),
        ],
    )


def cluster_options(workers_help: str) -> Callable[[F], F]:
    """``--scheduler ADDRESS`` and ``--workers N`` (parameters ``scheduler``, ``workers``):
    a Dask scheduler, or the processes of a LocalCluster on 127.0.0.1 (:mod:`vatc.cluster`)."""

    def decorate(f: F) -> F:
        return _stack(
            f,
            [
                click.option(
                    "--scheduler",
                    metavar="ADDRESS",
                    help="Submit to this Dask scheduler (tcp://HOST:PORT) instead of a "
                    "LocalCluster.",
                ),
                click.option(
                    "--workers", type=click.IntRange(min=1), default=None, help=workers_help
                ),
            ],
        )

    return decorate


def check_cluster(scheduler: str | None, workers: int | None) -> None:
    """``--workers`` and ``--scheduler`` exclude each other (the scheduler's workers run)."""
    if scheduler is not None and workers is not None:
        from vatc.errors import VatcInputError

        raise VatcInputError(
            "--workers", "no --workers with --scheduler (its workers run)", workers
        )


def summary_option(f: F) -> F:
    """``--summary FILE.csv`` (parameter ``summary``): the metrics table as CSV."""
    return click.option(
        "--summary",
        type=click.Path(dir_okay=False),
        metavar="FILE.csv",
        help="Write the metrics (tracking, tail, control effort) as CSV, one row per run.",
    )(f)


def write_summary(summary: str | None, runs: Mapping[str, Mapping]) -> None:
    """Write ``--summary`` if given (its folder was checked before the runs)."""
    if summary is None:
        return
    from vatc.simulation.results import write_summary_csv

    write_summary_csv(summary, runs)


def progress_reporter(progress: bool | None, quiet: bool, label: str) -> Progress:
    """The reporter of :func:`progress_options`: off when quiet, else as ``--progress`` says."""
    return Progress(False if quiet else progress, label)


#: arms from this many joints take seconds to minutes to derive (10: 2 s, 20: 12 s, 50: 31 s
#: idle): their loading says so (a stage line), smaller ones load in well under a second
LARGE_ARM = 8


def load(
    scenario: str | None,
    overrides: Sequence[str] = (),
    *,
    step: float | None = None,
    horizon: float | None = None,
    derive: bool = True,
) -> Scenario:
    """The scenario with ``--set``, ``--horizon`` and ``--step`` applied (in that order);
    ``derive=False`` for a command that only prints it (no symbolic model derived).

    A large arm (:data:`LARGE_ARM` joints or more) is checked without its model first, then
    its model is derived between two stage lines of the running command's progress reporter
    (``--progress``/``-q`` of the command; a terminal by default)."""
    from vatc.scenarios import load_scenario

    given: list[str | tuple[str, str]] = list(overrides)
    if horizon is not None:
        given.append(("--horizon", f"horizon={horizon!r}"))
    if step is not None:
        given.append(("--step", f"step={step!r}"))
    checked = load_scenario(scenario, given, derive=False)
    if not derive:
        return checked
    n = checked.model.n
    if n < LARGE_ARM:
        return load_scenario(scenario, given)
    import time

    bar = _command_reporter()
    bar(f"deriving the symbolic model of {n} joints (about half a minute for 50)")
    start = time.perf_counter()
    loaded = load_scenario(scenario, given)
    bar(f"model of {n} joints derived, {time.perf_counter() - start:.1f} s")
    return loaded


def _command_reporter() -> Progress:
    """The progress reporter of the command that is running, from its own options."""
    ctx = click.get_current_context(silent=True)
    params = ctx.params if ctx is not None else {}
    label = ctx.command_path if ctx is not None else "vatc"
    return progress_reporter(params.get("progress"), bool(params.get("quiet")), label)
