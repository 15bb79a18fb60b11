"""Issue 14.4 (file names): a scenario or model name reaches the figure file names of
``compare --plot``; a hostile name — traversal, separators, NUL and control characters,
300 characters, dots only — writes nothing outside the folder the user gave, and never
crashes. (XML and C escaping of names: the FMU builder's tests.)"""

from __future__ import annotations

import pytest
from hostile import error_lines, leftovers, run_vatc, short_scenario

from vatc.errors import VatcInputError
from vatc.outputs import MAX_NAME_BYTES, safe_file_name
from vatc.simulation.plots import figure_paths


def hostile_names() -> dict[str, str]:
    """One or more names per class, generated."""
    names = {}
    for depth in (1, 2, 8):
        names[f"traversal {depth}"] = "../" * depth + "escape"
        names[f"traversal windows {depth}"] = "..\\" * depth + "escape"
    names["absolute"] = "/etc/passwd"
    names["home"] = "~/x"
    for code in list(range(32)) + [127]:
        names[f"control {code}"] = f"a{chr(code)}b"
    for length in (255, 300, 5000):
        names[f"long ascii {length}"] = "n" * length
        names[f"long multibyte {length}"] = "é" * length
    for dots in (".", "..", "...", "./.", "../.."):
        names[f"dots {dots}"] = dots
    names["empty"] = ""
    names["spaces"] = "   "
    names["right-to-left override"] = "x\u202egnp.exe"
    names["separator only"] = "/"
    names["glob"] = "*?[]"
    names["shell"] = "$(rm -rf ~); `id`"
    return names


NAMES = hostile_names()


@pytest.mark.parametrize("kind", sorted(NAMES))
def test_a_hostile_name_stays_in_the_folder(tmp_path, kind):
    name = NAMES[kind]
    safe = safe_file_name(name)
    assert safe and safe not in (".", "..") and not safe.startswith(".")
    assert "/" not in safe and "\\" not in safe and "\0" not in safe
    assert safe.isprintable() and len(safe.encode()) <= MAX_NAME_BYTES
    folder = tmp_path / "plots"
    paths = figure_paths(name, folder)
    assert len(paths) == 2 and len(set(paths)) == 2
    for path in paths:
        assert path.resolve().parent == folder.resolve(), path
        assert len(path.name.encode()) < 255
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plots"]


def test_safe_names_keep_ordinary_names():
    for name in ("paper", "study-long", "paper_suggested", "arm.v2", "a+b"):
        assert safe_file_name(name) == name


@pytest.mark.parametrize(
    "source", ["a\nb.toml", "\x1b[31mred.toml", "x" * 10_000 + ".toml", "nul\0.toml"]
)
def test_a_hostile_file_name_in_an_error_is_one_bounded_line(source):
    text = str(VatcInputError("horizon", "a positive number", -1, source))
    assert "\n" not in text and "\x1b" not in text and "\0" not in text
    assert len(text) < 600


def test_compare_plot_with_a_hostile_scenario_name(work):
    # the scenario's name: dots, a backslash, BEL and 300 characters ('/' is refused by the
    # loader: tests/cli/test_conventions.py)
    cwd, tmpdir = work
    name = "..\\.." + "x" * 300 + "\u0007y"
    scenario = short_scenario(cwd, horizon=0.5, name=name)
    out = run_vatc(["compare", str(scenario), "--plot", "figs"], cwd, tmpdir)
    assert out.returncode == 0, out.stderr[-2000:]
    assert error_lines(out.stderr) == []
    figures = sorted(p.name for p in (cwd / "figs").iterdir())
    assert len(figures) == 2 and all(f.endswith(".png") for f in figures), figures
    assert sorted(p.name for p in cwd.iterdir()) == ["figs", "short.toml"]
    assert sorted(p.name for p in tmpdir.iterdir()) == []
    assert leftovers(cwd) == []
