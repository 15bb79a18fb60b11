"""``vatc cosim`` (issue: co-simulation through fmpy with traces in rerun)."""

from __future__ import annotations

import click


@click.command()
@click.argument("scenario", required=False)
def cosim(scenario: str | None) -> None:
    """Co-simulate the controller and plant FMUs of SCENARIO."""
    from vatc.cli import not_yet_available

    not_yet_available("cosim")
