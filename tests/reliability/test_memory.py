"""Issue 14.2 / 15.4: a run too large for the machine is refused before anything is derived
or allocated, as one line naming the option and the estimate and how to proceed; the
estimate is checked against the memory a real run takes."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hostile import error_lines, run_vatc, short_scenario

from vatc import memory
from vatc.errors import VatcInputError
from vatc.scenarios import load_scenario


def test_sizes_parse():
    assert memory.parse_size("512M") == 512 * 2**20
    assert memory.parse_size("1.5g") == int(1.5 * 2**30)
    assert memory.parse_size("2048") == 2048
    for bad in ("", "x", "-1G", "1e400", "nanG", "1Q"):
        with pytest.raises(VatcInputError):
            memory.parse_size(bad)


def test_the_limit_is_half_the_memory_unless_set(monkeypatch):
    monkeypatch.delenv(memory.ENV, raising=False)
    physical = memory.physical_memory()
    assert memory.limit() == (physical // 2 if physical else 8 * 2**30)
    monkeypatch.setenv(memory.ENV, "3G")
    assert memory.limit() == 3 * 2**30
    memory.set_limit(2**20)
    try:
        assert memory.limit() == 2**20
    finally:
        memory.set_limit(None)


def test_the_simulation_estimate_bounds_the_memory_a_run_takes():
    """tracemalloc sees numpy's allocations: the peak of a 5 s run (5001 points) against the
    estimate. Within a factor of 3 either way: an estimate, not a count."""
    from vatc.simulation.monolithic import simulate

    sc = load_scenario("paper").replace(horizon=5.0)
    simulate(sc.replace(horizon=0.01))  # derive and compile outside the measurement
    tracemalloc.start()
    try:
        result = simulate(sc)
        # the CSV writer's table, the last copy a `simulate --csv` makes
        np.column_stack([np.asarray(c, dtype=float) for c in result.csv_columns().values()])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = memory.simulation_bytes(2, 1, 3 * 1 + 9 * 2 + 7, sc.n_steps + 1)
    print(f"peak {peak / 2**20:.2f} MiB, estimate {estimate / 2**20:.2f} MiB")
    assert peak / 3 < estimate < 3 * peak, (peak, estimate)


def test_the_cosim_estimate_bounds_the_memory_a_run_takes(tmp_path):
    """The same for the co-simulation master over real FMUs (4 s, 4001 points)."""
    from vatc.cosim.master import Master
    from vatc.fmu_build import build_fmus

    sc = load_scenario("paper").replace(horizon=4.0)
    paths = build_fmus(sc, tmp_path)
    with Master(sc.replace(horizon=0.01), paths.controller, paths.plant) as master:
        master.run(progress=False)  # load and warm up outside the measurement
    tracemalloc.start()
    try:
        with Master(sc, paths.controller, paths.plant) as master:
            result = master.run(progress=False)
            np.column_stack([np.asarray(c, dtype=float) for c in result.csv_columns().values()])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = memory.cosim_bytes(2, 1, sc.n_steps + 1)
    print(f"peak {peak / 2**20:.2f} MiB, estimate {estimate / 2**20:.2f} MiB")
    assert peak / 3 < estimate < 3 * peak, (peak, estimate)


def test_an_estimate_past_the_limit_is_refused_naming_the_option():
    memory.set_limit(2**30)
    try:
        with pytest.raises(VatcInputError) as err:
            memory.require_cosim(2, 1, 10.0, 1e-9)
    finally:
        memory.set_limit(None)
    text = str(err.value)
    assert err.value.field == "--step"
    assert "1e+10 steps" in text and "TiB" in text and "vatc --max-memory" in text


def test_the_refusal_comes_before_the_model_is_derived(monkeypatch):
    import vatc.simulation.monolithic as reference

    def no_derivation(scenario):
        raise AssertionError("derived before the size check")

    monkeypatch.setattr(reference, "closed_loop", no_derivation)
    sc = load_scenario("paper").replace(horizon=1e6, step=1e-6)
    with pytest.raises(VatcInputError, match="memory limit"):
        reference.simulate(sc)


# (arguments, what the line starts with after "vatc: error: ") — each refused as one line,
# exit 2, before any run, naming the file or option that set the key, and the key
TOO_LARGE = {
    "cosim --step 1e-9": (["cosim", "{scenario}", "--step", "1e-9"], "--step: expected"),
    "cosim, tiny step in the file": (["cosim", "{tiny}"], "{tiny}: step: expected"),
    "cosim --set horizon=1e7": (
        ["cosim", "{scenario}", "--set", "horizon=1e7"],
        "--set horizon=1e7: horizon: expected",
    ),
    "simulate, tiny step in the file": (["simulate", "{tiny}"], "{tiny}: step: expected"),
    "simulate --step 1e-9": (["simulate", "{scenario}", "--step", "1e-9"], "--step: step:"),
    "compare, tiny step in the file": (["compare", "{tiny}"], "{tiny}: step: expected"),
    "compare --horizon 1e8": (
        ["compare", "{scenario}", "--horizon", "1e8"],
        "--horizon: horizon: expected",
    ),
    "verify --samples at a 100M limit": (
        ["--max-memory", "100M", "verify", "{scenario}", "--samples", "10000000"],
        "--samples: expected",
    ),
}


@pytest.mark.parametrize("case", sorted(TOO_LARGE))
def test_too_large_runs_are_one_line(work, case):
    cwd, tmpdir = work
    args, start = TOO_LARGE[case]
    scenario = short_scenario(cwd, horizon=10.0)
    tiny = cwd / "tiny.toml"
    tiny.write_text(scenario.read_text().replace("step = 0.001", "step = 1e-10"))
    args = [a.replace("{scenario}", str(scenario)).replace("{tiny}", str(tiny)) for a in args]
    out = run_vatc(args, cwd, tmpdir)
    assert out.returncode == 2, out.stderr[-2000:]
    lines = error_lines(out.stderr)
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert lines[0].startswith("vatc: error: " + start.replace("{tiny}", str(tiny))), lines[0]
    assert "needing about" in lines[0] and "--max-memory" in lines[0], lines[0]


def test_the_scenario_says_what_set_a_key():
    """source_of / grid_origin: the last override of a key (or of a table above it), else
    the file."""
    sc = load_scenario("paper", ["gains.kp=200", ("--step", "step=0.002"), "gains.kp=3"])
    assert sc.source_of("gains.kp") == "--set gains.kp=3"
    assert load_scenario("paper", ["gains.kv=7"]).source_of("gains.kv.x") == "--set gains.kv=7"
    assert sc.source_of("step") == "--step"
    assert sc.source_of("horizon") == sc.source
    assert sc.grid_origin() == ("step", "--step")
    assert load_scenario("paper", ["horizon=20"]).grid_origin() == ("horizon", "--set horizon=20")
    plain = load_scenario("paper")
    assert plain.grid_origin() == ("step", plain.source) and plain.source
