"""The sweep's run options (a frozen RunOptions) and the row schema written in one place."""

from __future__ import annotations

import dataclasses

import pytest

from vatc.errors import VatcInputError
from vatc.simulation.tolerances import ODE_ATOL, ODE_RTOL
from vatc.sweep.options import HEAD, TAIL, RunOptions, parse_run, result_row
from vatc.sweep.points import expand
from vatc.sweep.results import schema
from vatc.sweep.run import run_point
from vatc.sweep.spec import load_spec


def test_parse_run_fills_the_defaults():
    run = parse_run({"what": "compare", "sigma": 0.5})
    assert run.laws == ("variant", "traditional", "sigma")  # compare with σ: three laws
    assert run.ode_rtol == ODE_RTOL == 1e-10 and run.ode_atol == ODE_ATOL == 1e-10
    assert run.metrics is not None and run.metrics[0] == "iae" and "diverged_at" in run.metrics
    assert parse_run({"what": "cosim"}).laws == ("variant",)
    verify = parse_run({"what": "verify"})
    assert verify.laws == () and verify.metrics is None
    assert verify.verify == ("constants", "conditions")
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.seed = 3  # type: ignore[misc]


def test_run_options_travel_as_plain_data():
    run = parse_run({"what": "simulate", "dq_noise": 0.02, "metrics": ["iae", "ise"]})
    data = run.to_mapping()
    assert data["laws"] == ["variant"] and data["metrics"] == ["iae", "ise"]
    assert isinstance(data["verify"], list) and data["dq_noise"] == 0.02
    assert RunOptions.from_mapping(data) == run


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ({"horizon": 1.0}, "run.horizon"),
        ({"what": "verify", "metrics": "holds"}, "run.metrics"),
        ({"what": "cosim", "laws": ["sigma"], "sigma": 1.0}, "run.laws"),
        ({"seed": 1.5}, "run.seed"),
    ],
)
def test_parse_run_names_the_field(table, field):
    with pytest.raises(VatcInputError) as info:
        parse_run(table)
    assert info.value.field == field


def test_the_row_schema_is_one_place(tmp_path):
    """A worker's row, a failed task's row and the Parquet schema list the same columns in
    the same order: HEAD, the varied keys, the metric columns, TAIL."""
    path = tmp_path / "s.toml"
    path.write_text(
        'scenario = "paper"\nset = { horizon = 0.5 }\n[[axes]]\nkey = "gains.kp"\nvalues = [60.0]\n'
        '[run]\nwhat = "simulate"\nmetrics = ["iae", "max_speed"]\n',
        encoding="utf-8",
    )
    spec = load_spec(str(path))
    (point,) = expand(spec)
    columns = [n for n, _ in HEAD] + ["gains.kp", "variant.iae", "variant.max_speed"]
    columns += [n for n, _ in TAIL]
    assert schema(spec).names == columns
    metrics = dict.fromkeys(spec.metric_columns(), 1.0)
    row = result_row(
        0, point.hash, point.values, metrics, status="ok", reason="", wall_time=0.1, worker="w"
    )
    assert sorted(row) == sorted(columns)
    assert list(row)[:3] == ["point", "hash", "gains.kp"]
    ran = run_point(point.payload())
    assert ran["status"] == "ok" and list(ran) == list(row)  # the worker's row: the same shape
