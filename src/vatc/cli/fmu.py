"""``vatc fmu build`` and ``vatc fmu variables`` (issue 5: FMU export)."""

from __future__ import annotations

import click

from vatc.cli.options import (
    LARGE_ARM,
    load,
    progress_options,
    progress_reporter,
    scenario_argument,
)
from vatc.cli.render import echo_json


@click.group()
def fmu() -> None:
    """Export the controller and the plant as FMI 2.0 and 3.0 co-simulation FMUs."""


@fmu.command()
@scenario_argument
@click.option(
    "--out",
    "out_dir",
    default=".",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Folder for controller.fmu and plant.fmu.",
)
@click.option(
    "--model-identifier",
    "model_identifier",
    default=None,
    metavar="NAME",
    help="Base of the modelIdentifiers, NAME_controller and NAME_plant (a C identifier; "
    "default vatc_<scenario name>).",
)
@click.option(
    "--fmi",
    "fmi",
    type=click.Choice(["2", "3", "both"]),
    default="both",
    show_default=True,
    help="FMI version: controller.fmu, plant.fmu (2.0) and/or controller-fmi3.fmu, "
    "plant-fmi3.fmu (3.0).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the paths and GUIDs as JSON.")
@progress_options
def build(
    scenario: str | None,
    overrides: tuple[str, ...],
    out_dir: str,
    model_identifier: str | None,
    fmi: str,
    as_json: bool,
    progress: bool | None,
    quiet: bool,
) -> None:
    """Build controller.fmu and plant.fmu for SCENARIO (default: paper), FMI 2.0 and 3.0.

    The controller is (11)-(12) with the scenario's gains, schedule and reference as start
    values; the plant is the true arm (with [plant] deviations). Needs a C compiler
    ($CC, else cc). Existing files are replaced only when every FMU has compiled.
    """
    from vatc.fmu_build.builder import build_fmus_detailed
    from vatc.fmu_build.ssp import write_system_structure
    from vatc.outputs import output_dir

    sc = load(scenario, overrides)
    versions = ("2", "3") if fmi == "both" else (fmi,)
    bar = progress_reporter(progress, quiet, "vatc fmu build")
    if sc.model.n >= LARGE_ARM:  # the C of a large arm takes minutes to generate and compile
        count = 2 * len(versions)
        bar(f"generating and compiling {count} FMUs of {sc.model.n} joints (minutes for 50)")
    built = build_fmus_detailed(
        sc, output_dir("--out", out_dir), model_identifier, versions, progress=bar
    )
    # the system structure (SSP, OSP) wires the FMI 2.0 units, which libcosim runs
    system = (
        write_system_structure(sc, built["controller"][0], built["plant"][0])
        if "controller" in built
        else {}
    )
    if as_json:
        out = {role: {"path": str(p), "guid": g} for role, (p, g) in built.items()}
        echo_json({**out, "system": {key: str(path) for key, path in system.items()}})
        return
    for role, (path, guid) in built.items():
        click.echo(f"{role:15s} {path}  {guid}")
    if system:
        click.echo(f"{'system':15s} {system['ssp']}  (SSP 1.0: both FMUs and their connections)")
        click.echo(f"{'':15s} {system['osp']}  (the same for libcosim)")


@fmu.command()
@scenario_argument
@click.option("--json", "as_json", is_flag=True, help="Print the variables as JSON.")
def variables(scenario: str | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Print the variable tables of both FMUs for SCENARIO (as in docs/fmu.md)."""
    from vatc.fmu_build.builder import fmu_specs
    from vatc.fmu_build.markdown import variables_markdown

    specs = dict(zip(("controller", "plant"), fmu_specs(load(scenario, overrides)), strict=True))
    if as_json:
        out = {
            role: [
                {
                    "name": v.name,
                    "value_reference": v.value_reference,
                    "type": v.type,
                    "causality": v.causality,
                    "variability": v.variability,
                    "start": v.start,
                    "min": v.minimum,
                    "max": v.maximum,
                    "unit": v.unit,
                    "description": v.description,
                }
                for v in spec.variables
            ]
            for role, spec in specs.items()
        }
        echo_json(out)
        return
    for role, spec in specs.items():
        click.echo(f"### {role}.fmu ({spec.model_identifier})\n")
        click.echo(variables_markdown(spec) + "\n")
