"""Sweep specs: validation, expansion into points, draws, hashes (no Dask here)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.errors import VatcInputError
from vatc.scenarios.overrides import apply_overrides, settings_of
from vatc.sweep.points import expand, point_hash
from vatc.sweep.spec import load_spec, shipped_names

GRID = """
name = "t-grid"
scenario = "paper"
set = { horizon = 0.5 }
[[axes]]
key = "gains.kp"
logspace = { start = 1, stop = 3, num = 3 }
[[axes]]
key = "trajectory.amplitude"
linspace = { start = 0.5, stop = 1.0, num = 2 }
[run]
what = "simulate"
"""

MC = """
name = "t-mc"
scenario = "paper"
[[axes]]
key = "gains.kv"
values = [80.0, 120.0]
[random]
samples = 50
seed = 7
[[random.draws]]
key = "plant.parameters.m1"
distribution = "uniform"
low = 0.8
high = 1.2
relative = true
[[random.draws]]
key = "plant.parameters.m2"
distribution = "uniform"
low = 0.8
high = 1.2
relative = true
[[random.draws]]
key = "run.seed"
distribution = "integers"
low = 3
high = 5
[run]
what = "compare"
dq_noise = 0.05
"""


def write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_grid_values_and_order(tmp_path):
    spec = load_spec(write(tmp_path, GRID))
    assert spec.axes[0].values == pytest.approx((10.0, 100.0, 1000.0), rel=1e-14)
    assert spec.axes[1].values == (0.5, 1.0)
    points = list(expand(spec))
    assert spec.size == len(points) == 6
    # the last axis runs fastest; every point holds its own resolved table
    assert [p.values["trajectory.amplitude"] for p in points] == [0.5, 1.0] * 3
    assert points[2].scenario["gains"]["kp"] == pytest.approx(100.0)
    assert points[2].scenario["trajectory"]["amplitude"] == 0.5
    assert all(p.scenario["horizon"] == 0.5 for p in points)
    assert len({p.hash for p in points}) == 6
    assert spec.metric_columns()[0] == "variant.iae"


def test_draws_are_seeded_relative_and_shared_by_the_grid(tmp_path):
    spec = load_spec(write(tmp_path, MC))
    points = list(expand(spec))
    assert len(points) == 100
    m1 = np.array([p.values["plant.parameters.m1"] for p in points[:50]])
    m2 = np.array([p.values["plant.parameters.m2"] for p in points[:50]])
    # relative to the model's m1 = 1 kg and m2 = 10 kg, uniform on ±20 %
    assert m1.min() >= 0.8 and m1.max() <= 1.2 and m1.std() > 0.05
    assert m2.min() >= 8.0 and m2.max() <= 12.0
    expected = np.random.default_rng(7).uniform(0.8, 1.2, 50)
    np.testing.assert_allclose(m1, expected, rtol=1e-15)
    seeds = {p.run["seed"] for p in points}
    assert seeds <= {3, 4, 5} and len(seeds) == 3
    # common random numbers: the second grid value sees the same draws
    assert [p.values["plant.parameters.m1"] for p in points[50:]] == list(m1)
    again = [p.hash for p in expand(load_spec(write(tmp_path, MC, "b.toml")))]
    assert again == [p.hash for p in points]


def test_hash_is_the_resolved_run_not_the_name():
    table = {"name": "a", "horizon": 1.0, "gains": {"kp": 100.0}}
    run = {"what": "simulate", "seed": 0, "metrics": ["iae"]}
    h = point_hash(table, run)
    assert point_hash({**table, "name": "b", "description": "x"}, run) == h
    assert point_hash(table, {**run, "metrics": ["ise"]}) == h  # same run, other columns
    assert point_hash({**table, "gains": {"kp": 100.5}}, run) != h
    assert point_hash(table, {**run, "seed": 1}) != h


def test_cases_axis_sets_several_keys():
    spec = load_spec("reproduction-robustness")
    points = {p.values["deviation"]: p for p in expand(spec)}
    assert len(points) == 5
    noisy = points["q̇ noise, std 0.5 rad/s"]
    assert noisy.run["dq_noise"] == 0.5 and "plant" not in noisy.scenario
    dist = points["torque disturbance (10, 10) sin 3t N·m"].scenario["plant"]["disturbance"]
    assert dist == {"amplitude": [10.0, 10.0], "omega": 3.0}
    assert points["none (baseline)"].run["laws"] == ["variant", "traditional", "sigma"]


def test_shipped_specs_load():
    names = shipped_names()
    assert {"reproduction-grid", "robustness-mc"} <= set(names)
    for name in names:
        spec = load_spec(name)
        assert spec.size >= 2 and spec.description
    grid = load_spec("reproduction-grid")
    omegas = [p.values["trajectory.omega"] for p in expand(grid)]
    assert omegas[:2] == [1.0, 2 * math.pi]


def test_overrides_apply_into_a_copy():
    base = {"gains": {"kp": 1.0}, "horizon": 2.0}
    out = apply_overrides(
        base, settings_of([("gains.kp", 5.0), ("plant.parameters.m1", 1.1)], "sweep")
    )
    assert out == {"gains": {"kp": 5.0}, "horizon": 2.0, "plant": {"parameters": {"m1": 1.1}}}
    assert base == {"gains": {"kp": 1.0}, "horizon": 2.0}
    with pytest.raises(VatcInputError, match="horizon: expected a table to hold the key"):
        apply_overrides(base, settings_of([("horizon.x", 1.0)], "sweep"))


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("name = 'x'\nbogus = 1", "bogus"),
        (
            "[[axes]]\nkey = 'gains.kp'\nvalues = [1.0]\nlinspace = {start=1, stop=2, num=2}",
            "axes[0]",
        ),
        ("[[axes]]\nkey = 'gains kp'\nvalues = [1.0]", "axes[0].key"),
        ("[[axes]]\nkey = 'gains.kq'\nvalues = [1.0, 2.0]", "gains.kq"),
        (
            "[random]\nsamples = 3\n[[random.draws]]\nkey = 'gains.kp'\ndistribution = 'beta'",
            "distribution",
        ),
        ("[run]\nwhat = 'fly'", "run.what"),
        ("[run]\nlaws = ['sigma']", "run.sigma"),
        ("[[axes]]\nkey = 'run.horizon'\nvalues = [1.0]", "run.horizon"),
        (
            "[[axes]]\nkey='gains.kp'\nvalues=[1.0]\n[report]\nheatmap={x='a', y='b', metric='c'}",
            "report.heatmap.x",
        ),
    ],
)
def test_bad_specs_name_file_and_field(tmp_path, text, field):
    path = write(tmp_path, text)
    with pytest.raises(VatcInputError) as info:
        load_spec(path)
    assert field in info.value.field and path in str(info.value)
    result = CliRunner().invoke(main, ["sweep", path])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vatc: error: ") and field in lines[0]


def test_sweep_list_and_show():
    runner = CliRunner()
    listing = runner.invoke(main, ["sweep", "list"])
    assert listing.exit_code == 0
    assert "reproduction-grid" in listing.output and "robustness-mc" in listing.output
    assert "     8 points" in listing.output
    shown = runner.invoke(main, ["sweep", "show", "reproduction-grid"])
    assert shown.exit_code == 0 and 'name = "reproduction-grid"' in shown.output


def test_documented_examples_load(tmp_path):
    """The spec of docs/sweeps.md and of the spec module's docstring are valid specs."""
    import re
    from pathlib import Path

    import vatc.sweep.spec as spec_module

    doc = (Path(__file__).resolve().parents[2] / "docs" / "sweeps.md").read_text()
    example = re.search(r"## The spec\n\n```toml\n(.*?)```", doc, re.S).group(1)
    assert load_spec(write(tmp_path, example, "doc.toml")).size == 7 * 3
    text = spec_module.__doc__
    block = text[text.index('    name = "gain-grid"') : text.index("Keys under")]
    example = "\n".join(line[4:] for line in block.splitlines())
    spec = load_spec(write(tmp_path, example, "docstring.toml"))
    assert spec.size == 5 * 2 * 100 and spec.report["heatmap"]["y"] == "deviation"
