"""``vatc scenario``: list the shipped scenarios, print one as TOML."""

from __future__ import annotations

import click


@click.group()
def scenario() -> None:
    """List and show scenario files."""


@scenario.command("list")
def list_scenarios() -> None:
    """List the scenarios shipped with vatc."""
    from vatc.errors import VatcInputError
    from vatc.scenarios import load_scenario, shipped_names

    names = shipped_names()
    width = max(map(len, names)) + 2
    for name in names:
        try:
            text = load_scenario(name).description
        except VatcInputError as err:  # e.g. a URDF robot whose package is not installed
            text = f"(unavailable here: {err})"
        click.echo(f"{name:{width}s}{text}")


@scenario.command("show")
@click.argument("name", required=False)
def show(name: str | None) -> None:
    """Print scenario NAME (a shipped name or a path) as TOML, to copy and edit."""
    from vatc.scenarios import load_scenario, scenario_text

    load_scenario(name)  # validate first: a bad file is reported, not printed
    click.echo(scenario_text(name)[1], nl=False)
