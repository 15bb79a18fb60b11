"""``vatc verify`` (issue: the theorem's conditions and the Lyapunov function)."""

from __future__ import annotations

import click


@click.command()
@click.argument("scenario", required=False)
def verify(scenario: str | None) -> None:
    """Check the theorem's conditions and the Lyapunov function for SCENARIO."""
    from vatc.cli import not_yet_available

    not_yet_available("verify")
