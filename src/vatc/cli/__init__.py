"""The ``vatc`` command group.

Every command lives in this package, one module per command or group (``vatc/cli/<name>.py``),
and imports the stages it drives only when it runs, so ``vatc --help`` loads neither casadi
nor fmpy. No code below ``vatc/cli`` uses click. This module assembles the group and turns bad
input into one line on stderr and exit code 2.
"""

from __future__ import annotations

from typing import Any

import click

from vatc import __version__
from vatc.cli.cosim import cosim
from vatc.cli.fmu import fmu
from vatc.cli.model import model
from vatc.cli.scenario import scenario
from vatc.cli.simulate import compare, simulate
from vatc.cli.sweep import sweep
from vatc.cli.verify import verify
from vatc.errors import VatcInputError

EXIT_BAD_INPUT = 2


class VatcGroup(click.Group):
    """A click group that reports :class:`VatcInputError` as one line, exit 2."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except VatcInputError as err:
            click.echo(f"vatc: error: {err}", err=True)
            ctx.exit(EXIT_BAD_INPUT)


@click.group(cls=VatcGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vatc")
def main() -> None:
    """vatc: variant adaptive tracking control of robot manipulators.

    Verify the stability conditions of the controller (11)-(12) for a scenario, simulate it,
    compare it with the traditional adaptive law, export controller and plant as FMI 2.0
    co-simulation FMUs, and co-simulate them with traces in rerun.

    SCENARIO arguments take a shipped name (vatc scenario list) or a TOML file; the
    default is the paper's numeric example. Start with: vatc verify
    """


for command in (verify, simulate, compare, fmu, cosim, scenario, model, sweep):
    main.add_command(command)
