"""Shipped scenarios (values of docs/errata.md) and bad scenario files naming the key."""

from __future__ import annotations

import copy
import math
import sys

import pytest

from vatc.control import LambdaSchedule
from vatc.errors import VatcInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vatc.scenarios import (
    load_scenario,
    scenario_from_mapping,
    scenario_text,
    shipped_names,
)


@pytest.fixture(scope="module")
def paper_data() -> dict:
    return tomllib.loads(scenario_text("paper")[1])


def test_shipped():
    assert {"paper", "paper-literal"} <= set(shipped_names())


def test_paper_scenario_matches_notes():
    s = load_scenario()  # the default is the paper's example
    assert s.name == "paper"
    links = s.model.links
    assert [(k.m, k.l, k.lc, k.I) for k in links] == [(1.0, 1.0, 1.0, 0.0), (10.0, 1.0, 1.0, 0.0)]
    assert s.model.angles == "absolute" and s.model.unknown == ("m2",)
    assert s.model.gravity == 9.81 and s.model.gravity_angle == 0.0
    assert (s.kp, s.kv, s.alpha, s.gamma) == (100.0, 100.0, 8.0, (2.0,))
    assert (s.q0, s.dq0, s.theta_hat0) == ((1.0, 0.1), (0.0, 0.0), (7.0,))
    assert s.lambda_schedule == LambdaSchedule.exponential(20.0, 1.0)
    assert s.trajectory.kind == "sine_cosine"
    assert s.trajectory.get("amplitude") == (1.0, 1.0)
    assert s.trajectory.get("omega") == pytest.approx(2 * math.pi)
    assert s.horizon == 10.0 and s.n_steps == 10000
    assert s.plant_model() is s.model


def test_paper_literal_differs_only_in_gravity():
    paper, literal = load_scenario("paper"), load_scenario("paper-literal")
    assert literal.model.gravity_angle == math.pi
    same = literal.replace(
        name=paper.name,
        description=paper.description,
        source=paper.source,
        model=paper.model,
    )
    assert same == paper


def test_load_from_path_round_trip(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(scenario_text("paper")[1], encoding="utf-8")
    mine = load_scenario(str(path))
    assert mine.name == "mine"  # named after its file: `scenario show` copies no name
    assert mine.replace(source="paper", name="paper") == load_scenario("paper")


def test_plant_deviation(paper_data):
    data = copy.deepcopy(paper_data)
    data["plant"] = {
        "parameters": {"m1": 1.1},
        "disturbance": {"amplitude": [0.5, 0.2], "omega": 3.0},
    }
    s = scenario_from_mapping(data)
    assert s.plant_model().links[0].m == 1.1 and s.model.links[0].m == 1.0
    assert s.plant.has_disturbance() and s.plant.disturbance_amplitude == (0.5, 0.2)


def _broken(paper_data, path: tuple, value) -> dict:
    data = copy.deepcopy(paper_data)
    table = data
    for key in path[:-1]:
        table = table[key]
    if value is _DELETE:
        del table[path[-1]]
    else:
        table[path[-1]] = value
    return data


_DELETE = object()


@pytest.mark.parametrize(
    "path, value, field",
    [
        (("colour",), "red", "colour"),  # unknown top-level key
        (("gains", "ki"), 1.0, "gains.ki"),  # unknown key in a table
        (("trajectory", "phase"), 1.0, "trajectory.phase"),
        (("horizon",), _DELETE, "horizon"),  # missing field
        (("gains", "kp"), _DELETE, "gains.kp"),
        (("initial", "theta_hat"), _DELETE, "initial.theta_hat"),
        (("gains", "kp"), math.nan, "gains.kp"),  # NaN
        (("gains", "kv"), -1.0, "gains.kv"),
        (("initial", "q"), [1.0, 0.1, 0.0], "initial.q"),  # vector of the wrong size
        (("gains", "gamma"), [2.0, 2.0], "gains.gamma"),
        (("initial", "dq"), [0.0, math.inf], "initial.dq"),
        (("model", "unknown"), ["m5"], "model.unknown"),  # unknown parameter name
        (
            ("model", "links"),
            [{"m": 0.0, "l": 1.0, "lc": 1.0}, {"m": 1, "l": 1, "lc": 1}],
            "model.links[1].m",
        ),  # non-positive mass
        (
            ("model", "links"),
            [{"m": 1.0, "l": -1.0, "lc": 1.0}, {"m": 1, "l": 1, "lc": 1}],
            "model.links[1].l",
        ),  # non-positive length
        (("lambda_schedule", "kind"), "cubic", "lambda_schedule.kind"),
        (("lambda_schedule", "b"), _DELETE, "lambda_schedule.b"),
        (("trajectory", "omega"), 30.0, "trajectory"),  # peak speed above gamma_bar (A2)
        (("step",), 20.0, "step"),
        (("plant",), {"parameters": {"m9": 1.0}}, "plant.parameters.parameter"),
    ],
)
def test_bad_scenario_names_the_key(paper_data, path, value, field):
    with pytest.raises(VatcInputError) as err:
        scenario_from_mapping(_broken(paper_data, path, value), "bad.toml")
    assert err.value.field == field
    assert str(err.value).startswith(f"bad.toml: {field}: expected")
    assert "\n" not in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(VatcInputError) as err:
        load_scenario(str(tmp_path / "missing.toml"))
    assert err.value.field == "scenario"
    bad = tmp_path / "bad.toml"
    bad.write_text("horizon = = 3\n", encoding="utf-8")
    with pytest.raises(VatcInputError) as err:
        load_scenario(str(bad))
    assert err.value.field == "toml" and str(bad) in str(err.value)
