"""``vatc scenario``: list the shipped scenarios, print one as TOML."""

from __future__ import annotations

import click


@click.group()
def scenario() -> None:
    """List and show scenario files."""


@scenario.command("list")
def list_scenarios() -> None:
    """List the scenarios shipped with vatc."""
    from vatc.scenarios import load_scenario, shipped_names

    names = shipped_names()
    width = max(map(len, names)) + 2
    for name in names:
        click.echo(f"{name:{width}s}{load_scenario(name).description}")


@scenario.command("show")
@click.argument("name", required=False)
def show(name: str | None) -> None:
    """Print scenario NAME (a shipped name or a path) as TOML, to copy and edit."""
    from vatc.scenarios import load_scenario, scenario_text

    load_scenario(name)  # validate first: a bad file is reported, not printed
    click.echo(scenario_text(name)[1], nl=False)
