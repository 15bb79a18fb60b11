"""The FMU cache: one build per model structure, atomic entries, corrupt entries rebuilt."""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile

import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.cosim.master import scenario_parameters
from vatc.fmu_build.cache import ROLES, cache_key, cache_root, cached_fmus


def _settable(scenario):
    return {role: set(scenario_parameters(scenario, role)) for role in ROLES}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VATC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_cache_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("VATC_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root()[0] == tmp_path / "xdg" / "vatc"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec: absolute only
    assert str(cache_root()[0]) == os.path.expanduser("~/.cache/vatc")
    monkeypatch.setenv("VATC_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_root()[0] == tmp_path / "mine"


def test_key_ignores_the_values_set_at_run_time_but_not_the_structure(paper):
    settable = _settable(paper)
    key = cache_key(paper, settable)
    # gains, schedule, horizon: set through FMU parameters -> the same FMUs
    other = paper.replace(kp=paper.kp * 2, horizon=3.0)
    assert cache_key(other, _settable(other)) == key
    # a parameter the caller does not set is part of the FMU: another key
    assert cache_key(paper, {"controller": settable["controller"], "plant": set()}) != key
    # another structure: the relative-angle arm
    relative = paper.replace(model=dataclasses.replace(paper.model, angles="relative"))
    assert cache_key(relative, _settable(relative)) != key


def test_second_run_reuses_the_build_and_a_corrupt_entry_is_rebuilt(cache, paper):
    paths, built = cached_fmus(paper, _settable(paper))
    assert built and all(p.is_file() for p in paths.values())
    entry = paths["controller"].parent
    assert entry.parent == cache / "fmus"
    manifest = json.loads((entry / "manifest.json").read_text())
    assert manifest["key"] == entry.name
    mtime = paths["plant"].stat().st_mtime_ns
    again, built = cached_fmus(paper.replace(kp=150.0), _settable(paper))
    assert not built and again == paths and paths["plant"].stat().st_mtime_ns == mtime
    # a truncated FMU (a crash of another writer, a full disk): detected, rebuilt
    paths["plant"].write_bytes(paths["plant"].read_bytes()[:100])
    fixed, built = cached_fmus(paper, _settable(paper))
    assert built and fixed == paths and zipfile.is_zipfile(fixed["plant"])
    assert [p.name for p in (cache / "fmus").iterdir()] == [entry.name]  # no leftovers


def test_cosim_cli_builds_once(cache, short_toml):
    runner = CliRunner()
    first = runner.invoke(main, ["cosim", str(short_toml), "--json", "--no-progress"])
    assert first.exit_code == 0, first.output
    second = runner.invoke(main, ["cosim", str(short_toml), "--json", "--no-progress"])
    assert second.exit_code == 0, second.output
    a, b = json.loads(first.stdout), json.loads(second.stdout)
    assert (a["fmu_cache"], b["fmu_cache"]) == ("built", "hit")
    assert a["controller"] == b["controller"] and os.path.isfile(b["controller"])
    assert a["runs"]["cosim"]["metrics"] == b["runs"]["cosim"]["metrics"]
    assert len(list((cache / "fmus").iterdir())) == 1


def test_unwritable_cache_folder_is_one_line(tmp_path, monkeypatch, short_toml):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("VATC_CACHE_DIR", str(blocker / "sub"))
    res = CliRunner().invoke(main, ["cosim", str(short_toml), "--no-progress"])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vatc: error: VATC_CACHE_DIR: expected"), lines


def test_two_processes_filling_one_entry_at_once(cache, tmp_path):
    """Both builds race for the rename: both get the same, valid entry, nothing left over."""
    import subprocess
    import sys

    script = (
        "import json; from vatc.scenarios import load_scenario; "
        "from vatc.cosim.master import scenario_parameters; "
        "from vatc.fmu_build.cache import ROLES, cached_fmus; sc = load_scenario('paper'); "
        "paths, built = cached_fmus(sc, {r: set(scenario_parameters(sc, r)) for r in ROLES}); "
        "print(json.dumps([str(paths['plant']), built]))"
    )
    env = {**os.environ, "VATC_CACHE_DIR": str(cache)}
    procs = [
        subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE)
        for _ in range(2)
    ]
    outs = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs[0][0] == outs[1][0]
    entries = list((cache / "fmus").iterdir())
    assert len(entries) == 1 and entries[0].name == os.path.basename(os.path.dirname(outs[0][0]))
    assert zipfile.is_zipfile(outs[0][0])
