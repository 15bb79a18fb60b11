"""The cache of certified constants (vatc.verification.cache): hits, keys, budgets, bad
entries, and the commands that share it (verify, cosim's W, sweeps)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from vatc.scenarios import load_scenario
from vatc.verification import cache
from vatc.verification.constants import Budget


@pytest.fixture
def disk(tmp_path, monkeypatch):
    """The disk cache on, in a folder of its own; the in-memory layer empty."""
    monkeypatch.setenv("VATC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("VATC_CONSTANTS_CACHE", raising=False)
    cache.clear_memory()
    yield tmp_path / "cache" / "constants"
    cache.clear_memory()


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


def _obtain(scenario, **options):
    return cache.obtain(scenario.model, scenario.trajectory, scenario.horizon, **options)


def test_stored_then_served_from_disk_with_the_same_values(disk, paper):
    first = _obtain(paper)
    assert first.source == "computed" and first.path is not None and first.path.exists()
    assert first.path.parent == disk and first.constants.converged
    cache.clear_memory()  # a new process, as far as the cache can tell
    again = _obtain(paper)
    assert again.source == "disk" and again.path == first.path
    assert again.constants == first.constants  # every field of every constant, exactly
    assert _obtain(paper).source == "memory"
    # the commands' own entry points: no search at all once cached
    assert cache.cached_constants(paper) == first.constants
    assert cache.certified_constants(paper) == first.constants


def test_the_key_follows_values_not_names(paper):
    arm, traj, horizon = paper.model, paper.trajectory, paper.horizon
    key = cache.cache_key(arm, traj, horizon, 1e-3)
    assert cache.cache_key(dataclasses.replace(arm, name="other"), traj, horizon, 1e-3) == key
    heavier = load_scenario("paper", ["model.links[2].m=10.5"]).model
    assert cache.cache_key(heavier, traj, horizon, 1e-3) != key
    relative = dataclasses.replace(arm, angles="relative")
    assert cache.cache_key(relative, traj, horizon, 1e-3) != key
    assert cache.cache_key(arm, traj, horizon, 1e-2) != key
    assert cache.cache_key(arm, traj, 2 * horizon, 1e-3) != key
    other = load_scenario("paper", ["trajectory.omega=3.0"]).trajectory
    assert cache.cache_key(arm, other, horizon, 1e-3) != key


def test_the_method_version_is_in_the_key(monkeypatch, paper):
    key = cache.cache_key(paper.model, paper.trajectory, paper.horizon, 1e-3)
    monkeypatch.setattr(cache, "method_digest", lambda: "a changed branch and bound")
    assert cache.cache_key(paper.model, paper.trajectory, paper.horizon, 1e-3) != key


def test_default_rtol_per_kind_of_arm():
    # closed forms 1e-3 (test_planar_closed_form), relative angles 1e-2, URDF arms the
    # verified-PD floor for every constant, so that the trig q-box searches converge
    assert cache.default_rtol(load_scenario("ur5").model) == 0.02
    assert cache.default_rtol(load_scenario("panda").model) == 0.02
    relative = load_scenario("study-4link", ["model.angles=relative"]).model
    assert cache.default_rtol(relative) == 1e-2
    assert cache.default_rtol(load_scenario("study-4link").model) == 1e-3


def test_budget_rules():
    assert cache.covers(Budget(boxes=1000), Budget(boxes=500))
    assert not cache.covers(Budget(boxes=500), Budget(boxes=1000))
    # boxes alone set no time limit: more than the default's 600 s, and than any limit
    assert cache.covers(Budget(boxes=10**6), Budget())
    assert not cache.covers(Budget(), Budget(boxes=500))
    assert cache.covers(Budget(seconds=30), Budget(seconds=10))
    assert not cache.covers(Budget(seconds=10), Budget(seconds=30))
    assert not cache.covers(Budget(seconds=10**6), Budget(boxes=10))


def test_an_unconverged_entry_serves_no_larger_budget(disk, paper):
    stopped = _obtain(paper, budget=Budget(boxes=300))
    assert not stopped.constants.converged  # c2 alone needs 70 767 boxes
    cache.clear_memory()
    assert _obtain(paper, budget=Budget(boxes=200)).source == "disk"  # smaller: served
    cache.clear_memory()
    bigger = _obtain(paper, budget=Budget(boxes=200_000))
    assert bigger.source == "computed" and bigger.constants.converged  # not the looser one
    assert bigger.constants.c2.certified < stopped.constants.c2.certified
    cache.clear_memory()
    # the converged entry replaced it and serves every budget, the small one too
    assert _obtain(paper, budget=Budget(boxes=300)).constants == bigger.constants


def _entry(path):
    return json.loads(path.read_text(encoding="utf-8"))


@pytest.mark.parametrize(
    "spoil",
    [
        lambda data: "not json {",
        lambda data: json.dumps({**data, "key": "0" * 64}),
        lambda data: json.dumps(
            {**data, "payload": {**data["payload"], "rtol": 0.5}}  # digest no longer matches
        ),
        # a certified upper bound below its attained value, with the digest made to match
        lambda data: _resealed(data, "c1", certified=1.0),
        lambda data: _resealed(data, "lambda_m", kind="upper"),
        lambda data: _resealed(data, "c2", certified="NaN"),
    ],
)
def test_an_entry_that_does_not_check_out_is_recomputed(disk, paper, spoil):
    first = _obtain(paper)
    path = first.path
    path.write_text(spoil(_entry(path)), encoding="utf-8")
    cache.clear_memory()
    again = _obtain(paper)
    assert again.source == "computed" and _values(again.constants) == _values(first.constants)
    assert _entry(path)["key"] == path.stem  # rewritten, whole


def _values(constants) -> list[dict]:
    """Every field but the time a search took."""
    return [{**dataclasses.asdict(c), "seconds": None} for c in constants.items()]


def _resealed(data: dict, name: str, **change) -> str:
    payload = data["payload"]
    payload["constants"][name].update(change)
    data["digest"] = cache._digest(payload)
    return json.dumps(data)


def test_off_neither_reads_nor_writes(disk, paper, monkeypatch):
    monkeypatch.setenv("VATC_CONSTANTS_CACHE", "off")
    assert _obtain(paper).path is None and not disk.exists()


def test_an_unwritable_cache_is_a_line_not_a_failure(tmp_path, monkeypatch, paper):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("VATC_CACHE_DIR", str(blocker / "sub"))
    monkeypatch.delenv("VATC_CONSTANTS_CACHE", raising=False)
    cache.clear_memory()
    lines: list[str] = []
    found = _obtain(paper, progress=lines.append)
    assert found.source == "computed" and found.constants.converged
    assert any(line.startswith("certified constants not cached:") for line in lines), lines
    cache.clear_memory()


def _vatc(args, env):
    return subprocess.run(
        [sys.executable, "-m", "vatc", *args], capture_output=True, text=True, env=env
    )


def test_verify_then_cosim_and_sweep_take_the_cached_constants(tmp_path):
    """verify stores; the W of cosim's traces and a verify sweep point find the same entry."""
    env = {k: v for k, v in os.environ.items() if k != "VATC_CONSTANTS_CACHE"}
    env["VATC_CACHE_DIR"] = str(tmp_path / "cache")
    first = _vatc(["verify", "--no-run", "--samples", "200", "--progress", "--json"], env)
    assert first.returncode == 1, first.stderr  # the paper's gains fail
    assert "certified λM{M} = " in first.stderr  # searched
    entries = list((tmp_path / "cache" / "constants").glob("*.json"))
    assert len(entries) == 1
    again = _vatc(["verify", "--no-run", "--samples", "200", "--progress", "--json"], env)
    assert f"certified constants from the cache ({entries[0]})" in again.stderr
    assert "certified λM{M} = " not in again.stderr  # no search
    assert json.loads(again.stdout)["constants"] == json.loads(first.stdout)["constants"]
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "s"\nscenario = "paper"\n[[axes]]\nkey = "gains.kp"\nvalues = [200.0]\n'
        '[run]\nwhat = "verify"\nverify = ["constants"]\n',
        encoding="utf-8",
    )
    code = (
        "from vatc.scenarios import load_scenario\n"
        "from vatc.cosim.bound import bound_terms\n"
        "from vatc.sweep.points import expand\n"
        "from vatc.sweep.run import run_point\n"
        "from vatc.sweep.spec import load_spec\n"
        "from vatc.verification import constants\n"
        "def refuse(*a, **k): raise AssertionError('a search ran')\n"
        "constants.compute_constants = refuse\n"
        "print(bound_terms(load_scenario('paper')))\n"
        f"(point,) = expand(load_spec({str(spec)!r}))\n"
        "row = run_point(point.payload())\n"
        "print(row['status'], row['const.c2'], row['reason'])\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr[-2000:]
    terms, row = run.stdout.strip().splitlines()
    assert "premises_hold=False" in terms
    c2 = json.loads(first.stdout)["constants"]["c2"]["upper"]
    assert row.startswith(f"ok {c2} "), row  # the same bound, no search
