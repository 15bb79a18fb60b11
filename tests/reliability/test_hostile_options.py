"""Issue 14.7: every numeric option of every command, found by walking the click tree (not a
list), refuses non-finite, unparsable and out-of-range values as one line naming the option,
exit 2, before any work; a negative --seed too. Usage errors are one line as well."""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner

from vatc.cli import main


def _options(command: click.Command, path: tuple[str, ...] = ()):
    for param in command.params:
        if isinstance(param, click.Option) and isinstance(
            param.type, (click.types.FloatParamType, click.types.IntParamType)
        ):
            long = [o for o in param.opts if o.startswith("--")]
            if long:
                yield path, long[0], param
    for name, sub in getattr(command, "commands", {}).items():
        yield from _options(sub, (*path, name))


NUMERIC = list(_options(main))
FLOAT_BAD = ["nan", "inf", "-inf", "1e400", "NaN", "x", ""]
INT_BAD = ["1.5", "x", str(10**30), str(-(10**30)), ""]


def _cases():
    for path, option, param in NUMERIC:
        is_int = isinstance(param.type, click.types.IntParamType)
        values = INT_BAD if is_int else FLOAT_BAD
        if param.name == "seed":
            values = [*values, "-1"]
        for value in values:
            yield pytest.param(path, option, value, id=f"{' '.join(path)} {option}={value!r}")


def test_the_walk_finds_the_numeric_options():
    found = {(" ".join(p), o) for p, o, _ in NUMERIC}
    # (verify --rtol is text checked by its own callback: tests/verification/test_cli.py)
    for expected in [("verify", "--samples"), ("cosim", "--step"), ("simulate", "--ode-rtol")]:
        assert expected in found, sorted(found)
    assert any(o == "--seed" for _, o, _ in NUMERIC)
    assert len(found) >= 10


@pytest.mark.parametrize("path, option, value", list(_cases()))
def test_a_hostile_option_value_is_one_line(path, option, value):
    result = CliRunner().invoke(main, [*path, option, value])
    assert result.exit_code == 2, (result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vatc: error: "), result.stderr
    assert option in lines[0], lines[0]
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "argv",
    [["simulate", "--no-such-option"], ["nosuchcommand"], ["fmu", "build", "a", "b", "c"]],
)
def test_usage_errors_are_one_line(argv):
    result = CliRunner().invoke(main, argv)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vatc: error: "), result.stderr


def test_a_bad_memory_limit_is_one_line():
    result = CliRunner().invoke(main, ["--max-memory", "lots", "scenario", "list"])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        "vatc: error: --max-memory: expected a size such as 512M, 8G or 1.5T, got 'lots'"
    )
