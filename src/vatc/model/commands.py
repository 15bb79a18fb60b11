"""``vatc model check``: the model's properties P1, P2, P5 and the printed regressor."""

from __future__ import annotations

import click


@click.group()
def model() -> None:
    """Inspect the symbolic manipulator model."""


@model.command()
@click.argument("scenario", required=False)
def check(scenario: str | None) -> None:
    """Check P1, P2 and P5 on the model of SCENARIO, and the printed regressor."""
    from vatc.cli import not_yet_available

    not_yet_available("model check")
