"""``--set`` with 1-based array indices: ``model.links[2].m=12``, ``initial.q[1]=0.3``.

Values checked against the closed form of the paper arm (docs/errata.md: with l1 = l2 = 1,
M(q) = [[m1 + m2, m2 c], [m2 c, m2]], c = cos(q2 − q1)) and against the unchanged scenario;
error lines checked whole.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from vatc.cli import main
from vatc.errors import VatcInputError
from vatc.model import ManipulatorModel
from vatc.outputs import safe_file_name
from vatc.scenarios import load_scenario
from vatc.scenarios.overrides import apply_overrides, covers, key_parts, settings_of

QS = np.random.default_rng(11).uniform(-np.pi, np.pi, (12, 2))


def paper_mass_matrix(q, m1: float, m2: float, l1: float = 1.0, l2: float = 1.0):
    """docs/errata.md: M = [[(m1 + m2) l1², m2 l1 l2 c21], [m2 l1 l2 c21, m2 l2²]]."""
    c = math.cos(q[1] - q[0])
    return np.array([[(m1 + m2) * l1**2, m2 * l1 * l2 * c], [m2 * l1 * l2 * c, m2 * l2**2]])


@pytest.mark.parametrize(
    ("setting", "m1", "m2", "l1"),
    [
        ("model.links[2].m=12", 1.0, 12.0, 1.0),
        ("model.links[1].m=3.5", 3.5, 10.0, 1.0),
        ("model.links[1].l=2", 1.0, 10.0, 2.0),
        ('model.links[2]={ m = 12.0, l = 1.0, shape = "point_mass_at_tip" }', 1.0, 12.0, 1.0),
    ],
)
def test_a_link_parameter_changes_m_of_q_as_the_closed_form(setting, m1, m2, l1):
    sc = load_scenario("paper", [setting])
    model = ManipulatorModel(sc.model)
    for q in QS:
        np.testing.assert_allclose(model.M(q), paper_mass_matrix(q, m1, m2, l1), rtol=0, atol=1e-12)
    assert sc.model.theta() == [m2]  # θ = [m2]: the model's (and the plant's) m2
    assert {k: sc.model.parameter_values()[k] for k in ("m1", "l1")} == {"m1": m1, "l1": l1}
    assert sc.plant_model() is sc.model


def test_an_index_changes_only_that_entry():
    base = load_scenario("paper")
    sc = load_scenario("paper", ["initial.q[2]=0.3", "initial.dq[1]=-0.5"])
    assert sc.q0 == (1.0, 0.3) and sc.dq0 == (-0.5, 0.0)
    assert sc.replace(name=base.name, q0=base.q0, dq0=base.dq0) == base
    links = load_scenario("paper", ["model.links[2].m=12"]).model.links
    assert (links[0], links[1].l, links[1].lc) == (base.model.links[0], 1.0, 1.0)


def test_the_whole_array_is_still_set_and_later_settings_win():
    assert load_scenario("paper", ["initial.q=[0.1, 0.2]"]).q0 == (0.1, 0.2)
    sc = load_scenario("paper", ["initial.q=[0.1, 0.2]", "initial.q[1]=0.7"])
    assert sc.q0 == (0.7, 0.2)


def test_nested_arrays_and_the_raw_table_copy():
    base = {"a": [[1, 2], [3, 4]], "b": [{"x": 1}]}
    out = apply_overrides(base, settings_of([("a[2][1]", 9), ("b[1].y", 2)], "t"))
    assert out == {"a": [[1, 2], [9, 4]], "b": [{"x": 1, "y": 2}]}
    assert base == {"a": [[1, 2], [3, 4]], "b": [{"x": 1}]}


def test_names_and_file_names_keep_the_key():
    sc = load_scenario("paper", ["model.links[02].m=12"])
    assert sc.name == "paper+model.links[2].m=12"  # the canonical key
    assert safe_file_name(sc.name) == "paper+model.links_2_.m=12"
    assert key_parts("model.links[2].m") == ("model", "links", 2, "m")


@pytest.mark.parametrize(
    ("key", "field", "blamed"),
    [
        (("initial", "q", 1), "initial.q", True),  # the array one of whose items was set
        (("initial", "q", 1), "initial.dq", False),
        (("model", "links", 2, "m"), "model.links[2].m", True),
        (("model", "links", 2, "m"), "model.links[1].m", False),
        (("model", "links", 2, "m"), "model.links[2]", False),  # the link table, not its m
        (("model", "links"), "model.links[2].m", True),
        (("gains", "kp"), "gains", False),
        (("gains", "kp"), "not a key: x", False),
    ],
)
def test_covers(key, field, blamed):
    assert covers(key, field) is blamed


def one_error_line(*args: str) -> str:
    result = CliRunner().invoke(main, list(args))
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("model.links[5].m=9", "model.links[5]: expected an index in 1..2, got 5"),
        (
            "model.links[0].m=9",
            "model.links[0]: expected an index in 1..2 (indices start at 1), got 0",
        ),
        ("initial.q[3]=1", "initial.q[3]: expected an index in 1..2, got 3"),
        ("gains.kp[1]=3", "gains.kp: expected an array to index, got 100.0"),
        ("gains[1]=3", "gains: expected an array to index (it is a table)"),
        ("initial.p[1]=3", "initial.p: expected an array to index (the key is not set)"),
        (
            "model.links[a].m=9",
            "model.links[a]: expected an integer index (1-based: the first is [1]), got 'a'",
        ),
        (
            "model.links[1.5].m=9",
            "model.links[1.5]: expected an integer index (1-based: the first is [1]), got '1.5'",
        ),
        (
            "model.links.2.m=9",
            "model.links: expected an index such as model.links[1] (an array of 2), got '2'",
        ),
        ("gains.kp.x=1", "gains.kp: expected a table to hold the key 'x', got 100.0"),
        # validation errors in an indexed key name the override, not the file
        ("model.links[2].m=-1", "model.links[2].m: expected a positive number, got -1"),
        (
            "initial.q[1]=abc",
            "initial.q: expected an array of 2 finite numbers (item 1: a finite number), got 'abc'",
        ),
    ],
)
def test_an_index_error_is_one_line_naming_the_set(setting, message):
    line = one_error_line("scenario", "show", "paper", "--set", setting)
    assert line == f"vatc: error: --set {setting}: {message}"


def test_a_malformed_key_is_refused_as_before():
    line = one_error_line("model", "show", "paper", "--set", "model.links[[2]].m=1")
    assert line == (
        "vatc: error: --set: expected KEY=VALUE with a dotted key, e.g. gains.kp=200 or "
        "model.links[2].m=12, got 'model.links[[2]].m=1'"
    )


def test_an_error_of_the_file_still_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    text = CliRunner().invoke(main, ["scenario", "show", "paper"]).stdout
    path.write_text(text.replace("kv = 100.0", "kv = -1.0"), encoding="utf-8")
    with pytest.raises(VatcInputError) as info:
        load_scenario(str(path), ["initial.q[1]=0.3", "model.links[2].m=12"])
    assert info.value.source == str(path) and info.value.field == "gains.kv"
