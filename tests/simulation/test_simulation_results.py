"""The CSV writer: header, exact round trip, atomic replacement."""

from __future__ import annotations

import numpy as np
import pytest

from vatc.errors import VatcInputError
from vatc.simulation import results
from vatc.simulation.results import read_csv, write_csv


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    cols = {"time": np.arange(5) * 0.1, "q[1]": rng.standard_normal(5), "V": rng.random(5) * 1e-300}
    path = tmp_path / "a.csv"
    write_csv(path, cols)
    assert path.read_text().splitlines()[0] == "time,q[1],V"
    back = read_csv(path)
    assert list(back) == list(cols)
    for k in cols:
        assert np.array_equal(back[k], cols[k])


def test_failed_write_leaves_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "a.csv"
    path.write_text("old\n")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(results.np, "savetxt", boom)
    with pytest.raises(OSError):
        write_csv(path, {"time": np.zeros(3)})
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_rejects_ragged_columns_and_missing_folder(tmp_path):
    with pytest.raises(ValueError):
        write_csv(tmp_path / "a.csv", {"a": np.zeros(3), "b": np.zeros(4)})
    with pytest.raises(VatcInputError):
        write_csv(tmp_path / "no" / "a.csv", {"a": np.zeros(3)})


def test_metrics_of_an_empty_run_are_empty():
    # A run cut before its first row (e.g. a co-simulation whose first exchange failed).
    from vatc.scenarios import load_scenario
    from vatc.simulation.monolithic import simulate

    run = simulate(load_scenario("paper").replace(horizon=0.01))
    empty = run.rows(len(run.time))
    assert len(empty.time) == 0
    assert empty.metrics() == {} and empty.tail_metrics() == {}
    assert run.tail_metrics()["tail_rms_error"] > 0  # the full run still has its tail
