"""``vatc verify``: the theorem's conditions and the Lyapunov function, checked and certified.

Exit codes: 0 every condition holds; 1 a condition fails (with the attained constants too);
3 undecided (holds with the attained constants, fails with the certified bounds); 2 bad
input; 130 / 143 interrupted by SIGINT / SIGTERM (no report written).
"""

from __future__ import annotations

import contextlib
import math
import sys
from typing import TYPE_CHECKING

import click

from vatc.cli.options import (
    check_cluster,
    cluster_options,
    grid_options,
    load,
    progress_options,
    progress_reporter,
    scenario_argument,
)
from vatc.cli.render import echo_json
from vatc.cluster import default_workers
from vatc.errors import VatcInputError
from vatc.verification.constant_table import (
    DEFAULT_BOXES,
    DEFAULT_RESERVE,
    DEFAULT_SECONDS,
    PD_RTOL_FLOOR,
    URDF_RTOL,
)

if TYPE_CHECKING:  # imported when the option is parsed: --help loads no casadi
    from vatc.verification.constants import Budget

EXIT_CODES = {"holds": 0, "fails": 1, "undecided": 3}
RTOL_RANGE = (1e-8, 0.5)


def _rtol(ctx: click.Context, param: click.Parameter, value: str | None) -> float | None:
    if value is None:
        return None
    try:
        x = float(value)
    except ValueError:
        x = math.nan
    lo, hi = RTOL_RANGE
    if not (math.isfinite(x) and lo <= x <= hi):
        raise VatcInputError("--rtol", f"a number in [{lo:g}, {hi:g}]", value)
    return x


def verify_workers(workers: int | None, scheduler: str | None) -> int | None:
    """The LocalCluster's size for ``--workers`` (None: serial, or the scheduler's workers).

    Unset: the usable cores (:func:`vatc.cluster.default_workers`); 1 (given, or one usable
    core): serial, no pool. A pool starts its cluster only when a search runs long
    (:mod:`vatc.verification.distributed`), so a short verification stays serial anyway."""
    if scheduler is not None:
        return None
    count = default_workers() if workers is None else workers
    return count if count > 1 else None


def _budget(ctx: click.Context, param: click.Parameter, value: str | None) -> Budget:
    """``N`` boxes per constant, or ``Ns`` seconds for all the constants."""
    from vatc.verification.constants import Budget

    if value is None:
        return Budget()
    text = value.strip().lower()
    expected = "a number of boxes (e.g. 500000) or of seconds (e.g. 30s), positive"
    try:
        if text.endswith("s"):
            seconds = float(text[:-1])
            if not (math.isfinite(seconds) and seconds > 0):
                raise ValueError
            return Budget(seconds=seconds)
        boxes = int(text)
        if boxes < 1:
            raise ValueError
        return Budget(boxes=boxes)
    except ValueError:
        raise VatcInputError("--budget", expected, value) from None


@click.command()
@scenario_argument
@grid_options
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--report", "report_path", metavar="FILE.md", help="Also write a Markdown report.")
@click.option(
    "--suggest",
    is_flag=True,
    help="Also print the smallest kp, kv that satisfy the conditions at this α, the α that "
    "satisfy them at this kp, kv, whether the suggested gains survive sampling at the step, "
    "and the smallest gains (kp, kv, α) that also pass the sampled-data check at the step "
    "(--step H or the scenario's), or the constraints that clash and the longest step "
    "with gains.",
)
@click.option(
    "--samples",
    default=20000,
    show_default=True,
    type=click.IntRange(100, 10_000_000),
    help="Samples per form of V in the Lyapunov check.",
)
@click.option(
    "--rtol",
    callback=_rtol,
    metavar="R",
    help="Relative tolerance of the branch and bound, in [1e-8, 0.5] "
    "[default: 1e-3 for two links and planar arms with absolute angles, 1e-2 for "
    f"relative angles, {URDF_RTOL:g} for URDF arms]. "
    f"λm, λM of URDF arms (method verified PD) use at least {PD_RTOL_FLOOR:g}.",
)
@click.option(
    "--budget",
    callback=_budget,
    metavar="N|Ts",
    help="When a constant's search stops unconverged: N boxes per constant, or T seconds "
    f"for all of them (e.g. 30s) [default: {DEFAULT_BOXES['exact']} boxes for the exact "
    f"search, {DEFAULT_BOXES['q-box']} for q-boxes, and at most {DEFAULT_SECONDS:g} s for "
    f"the whole run, the searches ending {DEFAULT_RESERVE:.0%} of it earlier for the checks "
    "after them]. Its bound still holds; an unconverged constant can leave a condition "
    "undecided.",
)
@click.option("--no-run", is_flag=True, help="Skip the invariance check along the simulation.")
@cluster_options(
    "Spread the branch and bound's boxes over N worker processes of a Dask LocalCluster on "
    "127.0.0.1, started only when a search first runs long (the values are the serial "
    f"run's); 1: serial [default: the usable cores, {default_workers()} here]."
)
@click.option(
    "--no-cache",
    is_flag=True,
    help="Neither read nor write the cache of certified constants (recompute them).",
)
@progress_options
def verify(
    scenario: str | None,
    overrides: tuple[str, ...],
    step: float | None,
    horizon: float | None,
    as_json: bool,
    report_path: str | None,
    suggest: bool,
    samples: int,
    rtol: float | None,
    budget: Budget,
    no_run: bool,
    scheduler: str | None,
    workers: int | None,
    no_cache: bool,
    progress: bool | None,
    quiet: bool,
) -> None:
    """Check the theorem's conditions and the Lyapunov function for SCENARIO.

    Certifies the constants of P2–P4 and η by interval branch and bound, checks (16), (17),
    (18) and λ1, λ2 > 0, searches for violations of the decrease bound (32) for the printed
    and the halved V of (24), checks V(t) and A2 along the reference run, and warns when the
    loop sampled at the scenario's step (τ held, as in the FMU) is unstable. No SCENARIO:
    the paper's example.

    Three answers: exit 0 when every condition holds (certified bounds), 1 when one fails
    (even with the attained constants: a real counterexample), 3 when it is undecided
    (holds with the attained constants, fails with the certified bounds: a smaller --rtol
    or a larger --budget may decide it); 2 on bad input; 130/143 on SIGINT/SIGTERM.

    The constants are cached (per arm, trajectory, rtol and method version; $VATC_CACHE_DIR/
    constants): verify, cosim's traces and sweeps share them. Long searches go to Dask
    workers: a LocalCluster of the usable cores unless --workers 1, or --scheduler URL.
    """
    from vatc.outputs import output_folder, write_text
    from vatc.verification import report as rep
    from vatc.verification import verify_scenario
    from vatc.verification.intervals import UnsupportedOperation

    check_cluster(scheduler, workers)
    sc = load(scenario, overrides, step=step, horizon=horizon)
    if report_path:
        output_folder("--report", report_path, create=True)
    bar = progress_reporter(progress, quiet, "vatc verify")
    pool: contextlib.AbstractContextManager = contextlib.nullcontext()
    workers = verify_workers(workers, scheduler)
    if workers is not None or scheduler is not None:  # dask imported once a cluster starts
        from vatc.verification.distributed import distributed_boxes

        pool = distributed_boxes(workers, scheduler, progress=bar)
    try:
        # a signal stops it between two native calls (vatc.interrupts): no report written
        with pool:
            result = verify_scenario(
                sc,
                rtol=rtol,
                budget=budget,
                samples=samples,
                run=not no_run,
                suggest_h=suggest,
                progress=bar,
                use_cache=False if no_cache else None,
            )
    except UnsupportedOperation as err:
        raise VatcInputError(
            "scenario",
            "a model and trajectory the interval interpreter can bound",
            str(err),
            sc.source,
        ) from None
    finally:
        bar.done()
    if report_path:  # atomic: temporary file + os.replace
        write_text(report_path, rep.to_markdown(result, with_suggestion=suggest))
    if as_json:
        echo_json(rep.to_json(result))
    else:
        click.echo(rep.to_text(result, with_suggestion=suggest), nl=False)
    sys.exit(EXIT_CODES[result.status])
