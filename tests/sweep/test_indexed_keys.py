"""A sweep over array elements (``model.links[2].m``, ``initial.q[1]``, 1-based) end to end:
spec, points, a LocalCluster run, Parquet/CSV/JSON columns, the report; and the errors of a
key whose index has no place, naming the spec file and field."""

from __future__ import annotations

import csv
import json

import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.scenarios import load_scenario
from vatc.simulation.monolithic import simulate
from vatc.sweep.points import expand
from vatc.sweep.results import read_manifest, read_results
from vatc.sweep.spec import load_spec

M2 = "model.links[2].m"
Q1 = "initial.q[1]"
SPEC = f"""
name = "t-index"
scenario = "paper"
set = {{ horizon = 0.2, "initial.q[2]" = 0.2 }}
axes = [
  {{ key = "{M2}", values = [8.0, 12.0], label = "m2" }},
  {{ key = "gains.kp", values = [80.0, 120.0] }},
]
random = {{ samples = 1, seed = 3, draws = [
  {{ key = "{Q1}", distribution = "uniform", low = 0.9, high = 1.1, relative = true }},
] }}
[run]
what = "simulate"
metrics = ["iae", "final_error"]
[report]
heatmap = {{ x = "{M2}", y = "gains.kp", metric = "variant.iae" }}
"""


def write(tmp_path, text: str) -> str:
    path = tmp_path / "t-index.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_points_set_the_indexed_entries(tmp_path):
    spec = load_spec(write(tmp_path, SPEC))
    points = list(expand(spec))
    assert [p.values[M2] for p in points] == [8.0, 8.0, 12.0, 12.0]
    q1 = points[0].values[Q1]
    assert 0.9 <= q1 <= 1.1 and all(p.values[Q1] == q1 for p in points)  # relative to q1 = 1
    for p in points:
        links = p.scenario["model"]["links"]
        assert [link["m"] for link in links] == [1.0, p.values[M2]]
        assert p.scenario["initial"]["q"] == [q1, 0.2]


def test_a_sweep_over_link_masses_runs_end_to_end(tmp_path):
    spec_path, out = write(tmp_path, SPEC), tmp_path / "out"
    argv = ["sweep", "run", spec_path, "--workers", "1", "--out", str(out), "--csv", "--plot"]
    result = CliRunner().invoke(main, [*argv, "--json", "--no-dashboard", "-q"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["ok"] == 4
    rows = read_results(out).to_pylist()
    assert [(r[M2], r["gains.kp"]) for r in rows] == [
        (8.0, 80.0),
        (8.0, 120.0),
        (12.0, 80.0),
        (12.0, 120.0),
    ]
    # each row is the run --set gives for the same keys (an independent path to the table)
    for r in rows[::3]:
        sets = [f"{M2}={r[M2]}", f"gains.kp={r['gains.kp']}", f"{Q1}={r[Q1]!r}"]
        sc = load_scenario("paper", ["horizon=0.2", "initial.q[2]=0.2", *sets])
        assert sc.model.links[1].m == r[M2] and sc.q0 == (r[Q1], 0.2)
        assert simulate(sc).metrics()["iae"] == pytest.approx(r["variant.iae"], rel=1e-9)
    assert rows[0]["variant.iae"] != rows[2]["variant.iae"]  # m2 changes the run
    with open(out / "results.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[2:4] == [M2, "gains.kp"] and Q1 in header
    assert [a["key"] for a in read_manifest(out)["axes"]] == [M2, "gains.kp"]
    assert (out / "figures" / "t-index-heatmap.png").stat().st_size > 10_000
    assert "4 of 4 points: 4 ok" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            (f'key = "{M2}"', 'key = "model.links[3].m"'),
            "axes[0].key: model.links[3]: expected an index in 1..2, got 3",
        ),
        (
            (f'key = "{Q1}"', 'key = "initial.q[0]"'),
            "random.draws[0].key: initial.q[0]: "
            "expected an index in 1..2 (indices start at 1), got 0",
        ),
        (
            ('"initial.q[2]" = 0.2', '"initial.q.x" = 0.2'),
            "set.initial.q.x: initial.q: "
            "expected an index such as initial.q[1] (an array of 2), got 'x'",
        ),
        (
            (f'key = "{M2}"', 'key = "model.links[two].m"'),
            "axes[0].key: expected "
            "model.links[two]: an integer index (1-based: the first is [1]), got 'two'",
        ),
    ],
)
def test_a_key_without_a_place_names_the_spec_and_field(tmp_path, change, message):
    path = write(tmp_path, SPEC.replace(*change, 1))
    result = CliRunner().invoke(main, ["sweep", "run", path])
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.strip().splitlines() == [f"vatc: error: {path}: {message}"]
