"""``vatc fmu build`` (issue: FMU export)."""

from __future__ import annotations

import click


@click.group()
def fmu() -> None:
    """Export the controller and the plant as FMI 2.0 co-simulation FMUs."""


@fmu.command()
@click.argument("scenario", required=False)
def build(scenario: str | None) -> None:
    """Build the controller and plant FMUs for SCENARIO."""
    from vatc.cli import not_yet_available

    not_yet_available("fmu build")
