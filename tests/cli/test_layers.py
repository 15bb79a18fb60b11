"""The import graph runs one way through the stages, and click stays in vatc.cli.

Every ``import`` in ``src/vatc`` (module level or inside functions: a lazy import that runs
backwards is still a backwards dependency) is read with ``ast``; a module may import its own
stage and the stages below it only, and the modules of one stage import each other without
a cycle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import vatc

ROOT = Path(vatc.__file__).parent

# the data flow, lowest first; a stage may import itself and the stages before it
LAYERS = [
    {"errors", "outputs", "validate", "text", "interrupts", "memory", "cluster", "lazy"},
    {"model"},
    {"control"},
    {"scenarios"},
    {"simulation"},
    {"verification"},
    {"fmu_build"},
    {"cosim"},
    {"sweep"},
    {"cli", "__main__"},
]
RANK = {stage: rank for rank, stages in enumerate(LAYERS) for stage in stages}


def _stage(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "vatc" or len(parts) == 1:
        return None
    return parts[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return found


def _modules() -> list[Path]:
    return sorted(p for p in ROOT.rglob("*.py") if p.name != "__init__.py" or p.parent != ROOT)


def _module_name(path: Path) -> str:
    parts = ["vatc", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _targets(path: Path, modules: set[str]) -> set[str]:
    """The vatc modules ``path`` imports: ``from pkg import sub`` is the module ``pkg.sub``
    (not the package), ``from mod import name`` the module ``mod``."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                target = sub if sub in modules else node.module
                if target in modules:
                    out.add(target)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _import_graph() -> dict[str, set[str]]:
    paths = {_module_name(p): p for p in ROOT.rglob("*.py")}
    modules = set(paths)
    return {name: _targets(path, modules) - {name} for name, path in paths.items()}


def test_no_import_cycle():
    """No cycle among vatc's modules (backwards imports are refused above, so a cycle could
    only be inside one stage, e.g. sweep/spec.py <-> points.py)."""
    cycles = _cycles(_import_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_test_sees_a_cycle(tmp_path):
    (tmp_path / "a.py").write_text("from vatc.sweep.points import expand\n", encoding="utf-8")
    (tmp_path / "b.py").write_text("def f():\n    from vatc.sweep import spec\n", encoding="utf-8")
    modules = {"vatc.sweep", "vatc.sweep.spec", "vatc.sweep.points"}
    graph = {
        "vatc.sweep.spec": _targets(tmp_path / "a.py", modules),
        "vatc.sweep.points": _targets(tmp_path / "b.py", modules),  # a lazy import counts
    }
    assert graph == {
        "vatc.sweep.spec": {"vatc.sweep.points"},
        "vatc.sweep.points": {"vatc.sweep.spec"},
    }
    assert _cycles(graph) == [["vatc.sweep.points", "vatc.sweep.spec"]]
    assert _cycles({"vatc.a": {"vatc.b"}, "vatc.b": set()}) == []


def test_every_stage_has_a_rank():
    stages = {p.relative_to(ROOT).parts[0].removesuffix(".py") for p in _modules()}
    assert stages <= set(RANK), f"stages without a layer: {sorted(stages - set(RANK))}"


def test_no_import_runs_backwards():
    backwards = []
    for path in _modules():
        own = path.relative_to(ROOT).parts[0].removesuffix(".py")
        for line, module in _imports(path):
            stage = _stage(module)
            if stage is not None and stage in RANK and RANK[stage] > RANK[own]:
                backwards.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not backwards, "\n".join(backwards)


def test_click_only_in_the_cli():
    users = [
        f"{path.relative_to(ROOT)}:{line}"
        for path in _modules()
        if path.relative_to(ROOT).parts[0] != "cli"
        for line, module in _imports(path)
        if module.split(".")[0] == "click"
    ]
    assert not users, users


def test_the_layer_test_sees_a_backwards_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from vatc.cosim.master import Master\n", encoding="utf-8")
    assert (2, "vatc.cosim.master.Master") in _imports(bad)


@pytest.mark.parametrize("argv", [["--help"], ["verify", "--help"], ["cosim", "--help"]])
def test_help_loads_neither_casadi_nor_fmpy(argv):
    code = (
        "import sys\nfrom vatc.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "heavy = sorted(m for m in ('casadi', 'fmpy', 'rerun', 'matplotlib') if m in sys.modules)\n"
        "print('LOADED', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "LOADED []" in out.stdout, out.stdout[-300:]


@pytest.mark.parametrize("module", ["vatc.sweep.options", "vatc.control"])
def test_the_sweep_options_load_no_casadi(module):
    """The run options (a sweep's [run], its row schema) and the control package's names
    are light: the package imports law.py and trajectories.py only when a name is used."""
    code = (
        f"import sys\nimport {module}\n"
        "from vatc.sweep.options import LAWS, RunOptions\n"
        "heavy = sorted(m for m in ('casadi', 'fmpy', 'rerun', 'matplotlib') if m in sys.modules)\n"
        "print('LOADED', heavy, LAWS)\n"
        "from vatc.control import AdaptiveLaw\n"  # the public name still there, casadi with it
        "print('THEN', 'casadi' in sys.modules, AdaptiveLaw.__module__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "LOADED [] ('variant', 'traditional', 'sigma')" in out.stdout, out.stdout[-300:]
    assert "THEN True vatc.control.law" in out.stdout, out.stdout[-300:]
