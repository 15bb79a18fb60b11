"""``vatc scenario``: list the shipped scenarios, print one as TOML."""

from __future__ import annotations

import click

from vatc.cli.options import load, scenario_argument
from vatc.cli.render import echo_json, text_table


@click.group()
def scenario() -> None:
    """List and show scenario files."""


@scenario.command("list")
@click.option("--json", "as_json", is_flag=True, help="Print the scenarios as JSON.")
def list_scenarios(as_json: bool) -> None:
    """List the scenarios shipped with vatc."""
    from vatc.errors import VatcInputError
    from vatc.scenarios import load_scenario, shipped_names

    scenarios, unavailable = [], {}
    for name in shipped_names():
        try:
            scenarios.append(load_scenario(name, derive=False))
        except VatcInputError as err:  # e.g. a URDF robot whose package is not installed
            unavailable[name] = str(err)
    if as_json:
        echo_json(
            {
                "scenarios": [
                    {
                        "name": sc.name,
                        "description": sc.description,
                        "model": sc.model.name,
                        "links": sc.model.n,
                        "unknown": list(sc.model.unknown),
                        "horizon": sc.horizon,
                        "step": sc.step,
                    }
                    for sc in scenarios
                ],
                "unavailable": unavailable,
            }
        )
        return
    rows = [[sc.name, sc.description] for sc in scenarios]
    rows += [[name, f"(unavailable here: {why})"] for name, why in unavailable.items()]
    click.echo(text_table(["scenario", "description"], rows))


@scenario.command("show")
@scenario_argument
def show(scenario: str | None, overrides: tuple[str, ...]) -> None:
    """Print SCENARIO (a shipped name or a path) as TOML, to copy and edit.

    Shipped scenarios set no name: a copy saved as my.toml is the scenario "my", so its
    outputs (figures, recordings) do not overwrite the shipped scenario's. With --set the
    changed table is printed (as TOML written by vatc: the file's comments are not kept).
    Every key is checked, but no model is derived (so it is quick for any arm): whether the
    dynamics are linear in the unknown parameters (P5) is checked by the commands that run.
    """
    from vatc.scenarios import scenario_table, scenario_text, to_toml

    # validate first (a bad file or --set is reported, not printed), deriving nothing: the
    # dynamics' linearity in θ (P5) is checked by the commands that run the scenario
    load(scenario, overrides, derive=False)
    if not overrides:
        click.echo(scenario_text(scenario)[1], nl=False)
        return
    _, table, _ = scenario_table(scenario, overrides)
    click.echo(to_toml(table), nl=False)
