"""Helpers of the hostile-input suite: scenario data covering every key, its numeric leaves,
and running ``vatc`` as a subprocess with a private TMPDIR."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from vatc.scenarios import scenario_text, shipped_names

Path_ = tuple  # a path into TOML data: keys and list indices


def shipped_data(name: str) -> dict:
    return tomllib.loads(scenario_text(name)[1])


def base_scenarios() -> dict[str, dict]:
    """Scenario data that together use every numeric key the loader knows: the shipped
    scenarios plus variants with the other trajectory kinds, λ schedules, link forms and
    gravity given in degrees."""
    out = {name: shipped_data(name) for name in shipped_names()}
    paper = shipped_data("paper")
    quintic = copy.deepcopy(paper)
    quintic["trajectory"] = {
        "kind": "quintic",
        "q_start": [0.0, 0.1],
        "q_end": [0.5, 0.2],
        "duration": 2.0,
        "start_time": 0.5,
    }
    quintic["lambda_schedule"] = {"kind": "power", "a": 5.0, "p": 1.5}
    quintic["model"]["links"] = [
        {"m": 1.0, "l": 1.0, "lc": 0.5, "I": 0.1},
        {"m": 2.0, "l": 0.8, "lc": 0.4, "I": 0.05},
    ]
    quintic["model"]["gravity_direction"] = 30.0
    out["variant-quintic-power"] = quintic
    setpoint = copy.deepcopy(paper)
    setpoint["trajectory"] = {"kind": "setpoint", "q": [0.2, -0.3]}
    setpoint["lambda_schedule"] = {"kind": "sigma", "sigma": 0.5}
    setpoint["plant"] = {
        "parameters": {"m1": 1.1, "l2": 1.05},
        "disturbance": {"amplitude": [0.5, 0.2], "omega": 3.0},
    }
    out["variant-setpoint-sigma"] = setpoint
    return out


def numeric_leaves(data: object, path: Path_ = ()) -> Iterator[tuple[Path_, object]]:
    """Every number in ``data`` (not bools), with its path."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from numeric_leaves(value, (*path, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from numeric_leaves(value, (*path, i))
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield path, data


def replaced(data: dict, path: Path_, value: object) -> dict:
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def dotted(path: Path_) -> str:
    return ".".join(str(p) for p in path)


ENV_KEEP = ("PATH", "HOME", "LANG", "LC_ALL", "CC", "VIRTUAL_ENV")


def vatc_env(tmpdir: Path, **extra: str) -> dict[str, str]:
    """A clean environment with a private TMPDIR (to find what a run leaves there)."""
    env = {k: os.environ[k] for k in ENV_KEEP if k in os.environ}
    env.update(TMPDIR=str(tmpdir), PYTHONUNBUFFERED="1", **extra)
    return env


def run_vatc(args: list[str], cwd: Path, tmpdir: Path, timeout: float = 120, **env: str):
    """``python -m vatc ARGS`` in ``cwd`` with TMPDIR = ``tmpdir``."""
    return subprocess.run(
        [sys.executable, "-m", "vatc", *args],
        cwd=cwd,
        env=vatc_env(tmpdir, **env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def error_lines(stderr: str) -> list[str]:
    """The ``vatc: ...`` lines of stderr (progress lines have a stage prefix)."""
    return [line for line in stderr.splitlines() if line.startswith("vatc:")]


def leftovers(*folders: Path) -> list[str]:
    """Temporary files or folders vatc may leave: names with .tmp, vatc- prefixes, probes."""
    found = []
    for folder in folders:
        for p in folder.rglob("*"):
            name = p.name
            if ".tmp" in name or name.startswith(("vatc-", ".vatc-")) or name.endswith(".tmp"):
                found.append(str(p.relative_to(folder)))
    return sorted(found)


@pytest.fixture
def work(tmp_path):
    """(cwd, tmpdir) of one subprocess run: both empty folders."""
    cwd, tmpdir = tmp_path / "cwd", tmp_path / "tmp"
    cwd.mkdir()
    tmpdir.mkdir()
    return cwd, tmpdir
