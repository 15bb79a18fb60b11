"""``vatc verify``: the theorem's conditions and the Lyapunov function, checked and certified.

Exit codes: 0 every condition holds; 1 a condition fails; 2 bad input.
"""

from __future__ import annotations

import sys

import click

from vatc.cli.render import Progress, echo_json
from vatc.errors import VatcInputError

EXIT_FAILS = 1


@click.command()
@click.argument("scenario", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--report", "report_path", metavar="FILE.md", help="Also write a Markdown report.")
@click.option(
    "--suggest",
    is_flag=True,
    help="Also print the smallest kp, kv that satisfy the conditions at this α, the α that "
    "satisfy them at this kp, kv, and whether the suggested gains survive sampling at the step.",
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
    default=1e-3,
    show_default=True,
    type=click.FloatRange(1e-8, 0.5),
    help="Relative tolerance of the branch and bound.",
)
@click.option("--no-run", is_flag=True, help="Skip the invariance check along the simulation.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def verify(
    scenario: str | None,
    as_json: bool,
    report_path: str | None,
    suggest: bool,
    samples: int,
    rtol: float,
    no_run: bool,
    quiet: bool,
) -> None:
    """Check the theorem's conditions and the Lyapunov function for SCENARIO.

    Certifies the constants of P2–P4 and η by interval branch and bound, checks (16), (17),
    (18) and λ1, λ2 > 0, searches for violations of the decrease bound (32) for the printed
    and the halved V of (24), checks V(t) and A2 along the reference run, and warns when the
    loop sampled at the scenario's step (τ held, as in the FMU) is unstable. No SCENARIO:
    the paper's example. Exit 0 when every condition of the theorem holds, 1 when one
    fails, 2 on bad input.
    """
    from vatc.outputs import output_folder, write_text
    from vatc.scenarios import load_scenario
    from vatc.verification import report as rep
    from vatc.verification import verify_scenario
    from vatc.verification.intervals import UnsupportedOperation

    if report_path:
        output_folder("--report", report_path)

    sc = load_scenario(scenario)
    progress = Progress(False if quiet else True, "vatc verify")
    try:
        result = verify_scenario(sc, rtol=rtol, samples=samples, run=not no_run, progress=progress)
    except UnsupportedOperation as err:
        raise VatcInputError(
            "scenario",
            "a model and trajectory the interval interpreter can bound",
            str(err),
            sc.source,
        ) from None
    finally:
        progress.done()
    if report_path:  # atomic: temporary file + os.replace
        write_text(report_path, rep.to_markdown(result, with_suggestion=suggest))
    if as_json:
        echo_json(rep.to_json(result))
    else:
        click.echo(rep.to_text(result, with_suggestion=suggest), nl=False)
    sys.exit(0 if result.holds else EXIT_FAILS)
