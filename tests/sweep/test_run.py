"""One point -> one row, with the real engine; the output folder's Parquet parts (no Dask)."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from vatc.control import LambdaSchedule
from vatc.errors import VatcInputError
from vatc.scenarios import scenario_from_mapping
from vatc.simulation.monolithic import MeasurementNoise, simulate
from vatc.sweep.points import expand
from vatc.sweep.results import ResultStore, done_hashes, read_results, write_csv
from vatc.sweep.run import run_point
from vatc.sweep.spec import load_spec

SPEC = """
name = "t-run"
scenario = "paper"
set = { horizon = 0.5 }
[[axes]]
key = "gains.kp"
values = [-5.0, 60.0]
[[axes]]
key = "run.dq_noise"
values = [0.0, 0.02]
[run]
what = "compare"
seed = 4
"""


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "t-run.toml"
    path.write_text(SPEC, encoding="utf-8")
    return load_spec(str(path))


@pytest.fixture(scope="module")
def rows(spec):
    return [run_point(p.payload()) for p in expand(spec)]


def test_a_row_holds_the_runs_own_metrics(spec, rows):
    """The row of (kp = 60, noise 0.02) equals both laws run directly with that noise."""
    point = list(expand(spec))[3]
    row = rows[3]
    assert row["point"] == 3 and row["hash"] == point.hash and row["status"] == "ok"
    assert row["gains.kp"] == 60.0 and row["run.dq_noise"] == 0.02
    sc = scenario_from_mapping(point.scenario)
    noise = MeasurementNoise(std=0.02, seed=4)
    for law, schedule in (("variant", sc.lambda_schedule), ("traditional", LambdaSchedule.none())):
        r = simulate(sc, lambda_schedule=schedule, noise=noise)
        m = r.metrics()
        assert row[f"{law}.iae"] == m["iae"]  # bit for bit: the same run
        assert row[f"{law}.max_speed"] == r.max_speed()
        assert row[f"{law}.diverged_at"] is None
    assert rows[2]["variant.iae"] != row["variant.iae"]  # the noise changes the run
    assert row["wall_time"] > 0 and ":" in row["worker"]


def test_a_bad_point_is_a_row_with_its_reason(rows):
    bad = rows[0]
    assert bad["status"] == "error" and "gains.kp" in bad["reason"]
    assert "positive" in bad["reason"] and "variant.iae" not in bad


def one_point(tmp_path, kp: str, *changes: tuple[str, str]):
    """The single point of SPEC with kp = ``kp``, no noise and the text ``changes``."""
    text = SPEC.replace("values = [-5.0, 60.0]", f"values = [{kp}]").replace(
        "values = [0.0, 0.02]", "values = [0.0]"
    )
    for old, new in changes:
        text = text.replace(old, new)
    path = tmp_path / "one.toml"
    path.write_text(text, encoding="utf-8")
    (point,) = expand(load_spec(str(path)))
    return point


def test_a_diverging_point_is_a_row(tmp_path):
    point = one_point(
        tmp_path,
        "0.01",
        ('scenario = "paper"', 'scenario = "paper-literal"'),
        ("horizon = 0.5", "horizon = 3.0, gains.kv = 0.01"),
    )
    row = run_point(point.payload())
    assert row["status"] == "diverged"
    assert 2.5 < row["variant.diverged_at"] < 2.6  # as tests/simulation: paper-literal, kp=kv=0.01
    assert "variant: diverged at t = 2.5" in row["reason"] and "10·γ̄" in row["reason"]


def test_verify_point_margins():
    """The paper's condition (16): kp + α kv = 900 against α² λM{M} ≈ 1313.6 (fails)."""
    spec = load_spec("reproduction-paper")
    (point, _) = expand(spec)
    payload = point.payload()
    payload["run"] = {**payload["run"], "what": "verify", "metrics": None}
    row = run_point(payload)
    assert row["status"] == "ok" and row["holds"] == 0.0
    assert row["cond.16.margin"] == pytest.approx(900 - 8**2 * 20.525, abs=1.0)
    assert row["const.lambda_M"] == pytest.approx(20.525, abs=0.05)
    assert row["cond.lambda1.margin"] < 0 and "fails: 16" in row["reason"]


def test_store_writes_parts_and_resume_reads_hashes(spec, rows, tmp_path):
    store = ResultStore(tmp_path / "out", spec)
    assert store.open(resume=False) == set()
    assert not (tmp_path / "out").exists()  # nothing written before the sweep starts
    store.start()
    store.add(rows[0])
    store.add(rows[1])
    store.flush()
    store.add(rows[2])
    store.flush()
    parts = sorted((tmp_path / "out" / "parts").glob("part-*.parquet"))
    assert len(parts) == 2 and pq.read_table(parts[0]).num_rows == 2
    assert done_hashes(tmp_path / "out") == {r["hash"] for r in rows[:3]}
    with pytest.raises(VatcInputError, match="--resume"):
        ResultStore(tmp_path / "out", spec).open(resume=False)
    again = ResultStore(tmp_path / "out", spec)
    assert again.open(resume=True) == {r["hash"] for r in rows[:3]}
    again.add(rows[3])
    again.flush()
    table = read_results(tmp_path / "out")
    assert table.column("point").to_pylist() == [0, 1, 2, 3]
    assert table.column("variant.iae").to_pylist()[3] == rows[3]["variant.iae"]
    assert table.column("variant.iae").to_pylist()[0] is None  # the error row: null metrics
    write_csv(table, tmp_path / "out" / "results.csv")
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0]
    assert header.startswith('"point","hash","gains.kp","run.dq_noise","variant.iae"')


def test_cosim_point_agrees_with_the_monolithic_run(tmp_path):
    """A cosim point (FMUs built for it, sampled at 1 ms) against the CVODES run of the same
    scenario: the IAE agrees to first order in the step (here within 2 %)."""
    point = one_point(
        tmp_path,
        "100.0",
        ('what = "compare"', 'what = "cosim"\nlaws = ["variant"]'),
        ("horizon = 0.5", "horizon = 0.3"),
    )
    row = run_point(point.payload())
    assert row["status"] == "ok", row["reason"]
    reference = simulate(scenario_from_mapping(point.scenario)).metrics()
    assert row["variant.iae"] == pytest.approx(reference["iae"], rel=0.02)
    assert row["variant.iae"] != reference["iae"]  # a different (sampled) run
