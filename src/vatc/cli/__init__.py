"""The ``vatc`` command group.

Every command lives in this package, one module per command or group (``vatc/cli/<name>.py``),
and imports the stages it drives only when it runs, so ``vatc --help`` loads neither casadi
nor fmpy. No code below ``vatc/cli`` uses click. This module assembles the group and turns
every failure into one line on stderr and an exit code (docs/errors.md):

- bad input (:class:`VatcInputError`, an option value click refuses, an output that cannot
  be written, a run too large for the memory limit): exit 2;
- SIGINT / SIGTERM (:mod:`vatc.interrupts`): the run unwinds, temporary files go, exit 130 /
  143 (whatever the command was about to answer);
- an ``OSError``, ``OverflowError`` or ``MemoryError`` no stage turned into one of these:
  one line, exit 2.
"""

from __future__ import annotations

import copy
import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import click

from vatc import __version__, interrupts
from vatc.cli import blas_threads  # noqa: F401  (before numpy loads)
from vatc.cli.cosim import cosim
from vatc.cli.fmu import fmu
from vatc.cli.model import model
from vatc.cli.scenario import scenario
from vatc.cli.simulate import compare, simulate
from vatc.cli.sweep import sweep
from vatc.cli.verify import verify
from vatc.errors import Interrupted, VatcInputError, VatcOutputError, one_line
from vatc.outputs import remove_temporaries

EXIT_BAD_INPUT = 2


class VatcGroup(click.Group):
    """A click group that turns bad input, failed writes and signals into one line."""

    def main(  # type: ignore[override]
        self, args: Sequence[str] | None = None, *, standalone_mode: bool = True, **kwargs: Any
    ) -> Any:
        """click's ``main``, with usage errors (an unknown option, a value click's own types
        refuse) as one line ``vatc: error: ...`` and exit 2, like every other bad input."""
        if not standalone_mode:
            return super().main(args, standalone_mode=False, **kwargs)
        try:
            code = super().main(args, standalone_mode=False, **kwargs)
        except click.UsageError as err:
            where = f" (see {err.ctx.command_path} --help)" if err.ctx is not None else ""
            where = _dash_hint(err, sys.argv[1:] if args is None else list(args)) or where
            click.echo(f"vatc: error: {one_line(err.format_message(), 600)}{where}", err=True)
            sys.exit(err.exit_code)
        except click.ClickException as err:
            err.show()
            sys.exit(err.exit_code)
        except VatcInputError as err:  # from a callback of the group's own options
            click.echo(f"vatc: error: {err}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except (click.Abort, KeyboardInterrupt):  # Ctrl-C while the arguments are parsed
            click.echo(_interrupted(2), err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)

    def invoke(self, ctx: click.Context) -> Any:
        message, code = None, None
        with interrupts.handling_signals():
            try:
                result = super().invoke(ctx)
                interrupts.checkpoint()  # a signal that arrived during the last CasADi call
                return result
            except VatcInputError as err:
                message, code = f"vatc: error: {err}", EXIT_BAD_INPUT
            except Interrupted as err:
                message, code = _interrupted(err.signum), err.exit_code
            except KeyboardInterrupt:  # Ctrl-C outside the handler's reach
                message, code = _interrupted(2), 130
            except OSError as err:
                message, code = f"vatc: error: {_os_error(err)}", EXIT_BAD_INPUT
            except OverflowError as err:  # valid numbers whose products leave float range
                message = (
                    f"vatc: error: a computation left float range ({one_line(str(err), 200)}): "
                    "the scenario's numbers are too large together"
                )
                code = EXIT_BAD_INPUT
            except MemoryError:
                message = (
                    "vatc: error: out of memory: the run needs more memory than is free "
                    "(a larger step, a shorter horizon or fewer --samples)"
                )
                code = EXIT_BAD_INPUT
            except (SystemExit, click.exceptions.Exit) as stop:
                if interrupts.received() is None:
                    raise
                code = getattr(stop, "exit_code", getattr(stop, "code", 1))
            finally:
                signum = interrupts.received()
                remove_temporaries()  # what an owner could not remove (a signal in its set-up)
        if signum is not None:  # a signal decides the exit code, even if the run completed
            if message is None and code == 0:
                message = _interrupted(signum)
            code = 128 + signum
        if message:
            click.echo(message, err=True)
        ctx.exit(code)


def _dash_hint(err: click.UsageError, args: Sequence[str]) -> str | None:
    """For an unknown option that is a file's name (``-dash.toml`` read as ``-d``) given to
    a command with an argument: say that the file goes after ``--``."""
    if not isinstance(err, click.NoSuchOption) or err.ctx is None:
        return None
    if not any(isinstance(p, click.Argument) for p in err.ctx.command.params):
        return None
    name = err.option_name
    # the token the option came from (-d of -dash.toml), if it names an existing file
    token = next((a for a in args if a.startswith(name) and a not in ("-", "--")), name)
    if token == name or not os.path.exists(token):
        return None
    return (
        f" (a file whose name starts with '-' goes after --: "
        f"{err.ctx.command_path} [OPTIONS] -- {one_line(token, 200)})"
    )


def _interrupted(signum: int) -> str:
    name = {2: "SIGINT", 15: "SIGTERM"}.get(signum, f"signal {signum}")
    return f"vatc: interrupted by {name}: stopped, temporary files removed"


def _os_error(err: OSError) -> str:
    from vatc.outputs import option_for

    if err.filename is None:  # e.g. stdout on a full disk
        return one_line(f"cannot write the output: {err.strerror or err}", 300)
    option = option_for(err.filename, "")
    if option:
        return str(VatcOutputError(option, err.filename, err.strerror or str(err)))
    return f"{one_line(str(err.filename), 300)}: {one_line(err.strerror or str(err), 200)}"


def _set_memory_limit(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    from vatc import memory

    memory.set_limit(None if value is None else memory.parse_size(value))


@click.group(cls=VatcGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vatc")
@click.option(
    "--max-memory",
    metavar="SIZE",
    expose_value=False,
    callback=_set_memory_limit,
    help="Refuse runs estimated to hold more than SIZE (e.g. 8G) [default: half of the "
    "physical memory, or $VATC_MAX_MEMORY].",
)
def main() -> None:
    """vatc: variant adaptive tracking control of robot manipulators.

    Verify the stability conditions of the controller (11)-(12) for a scenario, simulate it,
    compare it with the traditional adaptive law, export controller and plant as FMI 2.0 and
    3.0 co-simulation FMUs, co-simulate them with traces in rerun, and sweep any scenario
    key over grids or Monte-Carlo draws on Dask.

    SCENARIO arguments take a shipped name (vatc scenario list) or a TOML file; the
    default is the paper's numeric example; --set KEY=VALUE changes any key of it (e.g.
    --set gains.kp=200). Start with: vatc verify

    Exit codes: 0 ok / holds, 1 fails / diverged / stopped early, 2 bad input, 3 undecided
    (verify), 130 SIGINT, 143 SIGTERM (docs/errors.md).
    """


# -- numeric options: finite, in range, refused as one line -----------------------------------
#: options whose integers must be non-negative (numpy seeds)
NON_NEGATIVE = {"seed"}
INT_LIMIT = 2**63 - 1  # what reaches C and numpy as an integer


def _option_name(param: click.Parameter) -> str:
    names = [o for o in getattr(param, "opts", []) if o.startswith("--")]
    return names[0] if names else (param.human_readable_name or str(param.name))


def _expected(inner: click.ParamType, kind: str) -> str:
    describe = getattr(inner, "_describe_range", None)
    low, high = getattr(inner, "min", None), getattr(inner, "max", None)
    if describe is not None and (low is not None or high is not None):
        return f"a finite {kind} in {describe()}"
    return f"a finite {kind}"


def _checked_convert(self: Any, value: Any, param: Any, ctx: Any) -> Any:
    """``convert`` of a hardened numeric type: click's own check, then finiteness/bounds,
    every refusal a :class:`VatcInputError` (one line) naming the option."""
    option = _option_name(param) if param is not None else "option"
    kind = "integer" if isinstance(self, click.types.IntParamType) else "number"
    expected = _expected(self, kind)
    try:
        x = self._vatc_base.convert(self, value, param, ctx)
    except click.BadParameter:
        raise VatcInputError(option, expected, value) from None
    if isinstance(x, float) and not math.isfinite(x):
        raise VatcInputError(option, expected, value)
    if isinstance(x, int) and not isinstance(x, bool):
        low = 0 if param is not None and param.name in NON_NEGATIVE else -INT_LIMIT
        if not low <= x <= INT_LIMIT:
            raise VatcInputError(option, f"an integer from {low} to {INT_LIMIT}", value)
    return x


def _harden(command: click.Command) -> None:
    """Give every float/int option of ``command`` (and its subcommands) the checks of
    :func:`_checked_convert`: ``--rtol nan``, ``--step inf``, ``--seed -1`` are bad input."""
    for param in command.params:
        base = type(param.type)
        if not issubclass(base, (click.types.FloatParamType, click.types.IntParamType)):
            continue
        if getattr(param.type, "_vatc_base", None) is not None:
            continue
        hardened = copy.copy(param.type)
        hardened.__class__ = type(
            base.__name__, (base,), {"convert": _checked_convert, "_vatc_base": base}
        )
        param.type = hardened
    for sub in getattr(command, "commands", {}).values():
        _harden(sub)


for command in (verify, simulate, compare, fmu, cosim, scenario, model, sweep):
    main.add_command(command)
_harden(main)
