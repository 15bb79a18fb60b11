"""``vatc simulate`` and ``vatc compare`` (issue: closed-loop simulation)."""

from __future__ import annotations

import click


@click.command()
@click.argument("scenario", required=False)
def simulate(scenario: str | None) -> None:
    """Simulate SCENARIO with the reference (CVODES) integrator."""
    from vatc.cli import not_yet_available

    not_yet_available("simulate")


@click.command()
@click.argument("scenario", required=False)
def compare(scenario: str | None) -> None:
    """Compare the variant law with the traditional one (lambda = 0) on SCENARIO."""
    from vatc.cli import not_yet_available

    not_yet_available("compare")
