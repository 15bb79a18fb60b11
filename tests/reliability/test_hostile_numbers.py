"""Issue 14.1 / 15.5: every numeric key of a scenario, given values past float range, huge,
tiny, non-finite, unicode, nested or of the wrong type, is one bounded VatcInputError naming
the key; never OverflowError, RecursionError or ValueError from int()/float()."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile import base_scenarios, dotted, numeric_leaves, replaced

from vatc import validate
from vatc.errors import MAX_ECHO, VatcInputError
from vatc.scenarios import Scenario, load_scenario, scenario_from_mapping

BASES = base_scenarios()


def nested(depth: int) -> list:
    value: list = [1.0]
    for _ in range(depth):
        value = [value]
    return value


# every class must be refused wherever a number is expected
REFUSED = {
    "int past float range": 10**400,
    "negative int past float range": -(10**400),
    "huge float": 1e200,
    "huge negative float": -1e200,
    "subnormal float": 5e-324,
    "inf": math.inf,
    "nan": math.nan,
    "unicode digit": "²",
    "numeric string": "1.0",
    "bool": True,
    "table": {"x": 1.0},
    "deep nesting": nested(40),
}
# allowed or refused depending on the key, but never anything but a VatcInputError
EITHER = {"zero": 0, "negative": -1.0, "negative zero": -0.0, "large": 1e6, "small": 1e-6}


def _check_error(err: VatcInputError, path: tuple, named: bool = True) -> None:
    text = str(err)
    assert "\n" not in text and len(text) < 1000, text[:300]
    if not named:  # a valid value may break a rule between keys (step <= horizon)
        return
    top = str(path[0])
    assert err.field.startswith(top), (err.field, dotted(path))
    # the key itself is named: the last named key of the path, or its table
    keys = [p for p in path if isinstance(p, str)]
    assert keys[-1] in err.field or keys[-2] in err.field, (err.field, dotted(path))


@pytest.mark.parametrize("base", sorted(BASES))
@pytest.mark.parametrize("kind", sorted(REFUSED))
def test_every_numeric_key_refuses(base, kind):
    data = BASES[base]
    leaves = list(numeric_leaves(data))
    assert len(leaves) >= 20  # the generator sees the whole scenario
    for path, _ in leaves:
        with pytest.raises(VatcInputError) as err:
            scenario_from_mapping(replaced(data, path, REFUSED[kind]), "hostile.toml")
        _check_error(err.value, path)


@pytest.mark.parametrize("base", sorted(BASES))
def test_every_numeric_key_answers_in_one_line(base):
    data = BASES[base]
    for path, _ in numeric_leaves(data):
        for value in EITHER.values():
            try:
                assert isinstance(scenario_from_mapping(replaced(data, path, value)), Scenario)
            except VatcInputError as err:
                _check_error(err, path, named=False)


def test_the_bases_load():
    for data in BASES.values():
        assert isinstance(scenario_from_mapping(data), Scenario)


@pytest.mark.parametrize("depth", [validate.MAX_DEPTH + 1, 400, 5000])
def test_deep_toml_is_one_line(tmp_path, depth):
    path = tmp_path / "deep.toml"
    text = "horizon = " + "[" * depth + "1" + "]" * depth + "\n"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(VatcInputError) as err:
        load_scenario(str(path))
    assert "nested at most" in str(err.value) or "horizon" in err.value.field


@pytest.mark.parametrize(
    "name", ["m²", "m２", "m٢", "lc" + "9" * 400, "I-1", "m0", "m 1", "J\x002", "mlc1e3"]
)
def test_hostile_parameter_names(name):
    data = replaced(BASES["paper"], ("model", "unknown"), [name])
    with pytest.raises(VatcInputError) as err:
        scenario_from_mapping(data, "hostile.toml")
    assert err.value.field == "model.unknown"
    assert "\n" not in str(err.value) and len(str(err.value)) < 1000


@pytest.mark.parametrize(
    "path, value",
    [
        (("initial", "q"), [0.0] * 500_000),  # a 500 000-element array
        (("trajectory", "kind"), "x" * (5 * 2**20)),  # a 5 MiB string
        (("lambda_schedule", "kind"), "\n".join(["line"] * 10_000)),
        (("model", "links"), [{"m": 1.0, "l": 1.0, "shape": "s" * 100_000}] * 2),
    ],
)
def test_error_lines_are_bounded(path, value):
    with pytest.raises(VatcInputError) as err:
        scenario_from_mapping(replaced(BASES["paper"], path, value), "big.toml")
    text = str(err.value)
    assert "\n" not in text
    assert len(text) < 3 * MAX_ECHO + 600, len(text)


def test_a_huge_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.toml"
    with open(path, "wb") as f:
        f.truncate(validate.MAX_FILE_BYTES + 1)  # sparse: costs no disk
    with pytest.raises(VatcInputError, match="a file of at most"):
        load_scenario(str(path))


def test_a_long_file_name_with_a_newline_stays_one_line():
    err = VatcInputError("horizon", "a number", 1, "/x/" + "a\nb" * 1000 + ".toml")
    assert "\n" not in str(err) and len(str(err)) < 1000


def _fifty_links(q_len: int) -> dict:
    data = replaced(BASES["paper"], ("model", "links"), [{"m": 1.0, "l": 0.1, "lc": 0.1}] * 50)
    data["trajectory"] = {"kind": "setpoint", "q": [0.0] * 50}
    data["initial"] = {"q": [0.0] * q_len, "dq": [0.0] * 50, "theta_hat": [7.0]}
    return data


def test_a_50_link_file_with_an_error_is_refused_before_the_model_is_derived(monkeypatch):
    # issue 15.4: the lengths are checked before the symbolic model (minutes for 50 links)
    import vatc.scenarios.parse as scenarios

    def no_derivation(description):
        raise AssertionError("the model was derived before the cheap checks")

    monkeypatch.setattr(scenarios, "model_of", no_derivation)
    start = time.perf_counter()
    with pytest.raises(VatcInputError) as err:
        scenario_from_mapping(_fifty_links(49), "fifty.toml")
    assert err.value.field == "initial.q"
    assert time.perf_counter() - start < 1.0
    # and the valid file does reach the derivation (so the check above could fail)
    with pytest.raises(AssertionError, match="derived"):
        scenario_from_mapping(_fifty_links(50), "fifty.toml")


def test_showing_a_valid_50_link_file_derives_nothing(tmp_path):
    """issue 22: vatc scenario show (and list) check every key but derive no model: a valid
    50-link file is printed in well under a second (it took 31 s when loading derived it)."""
    from vatc.scenarios import to_toml

    path = tmp_path / "fifty.toml"
    path.write_text(to_toml(_fifty_links(50)), encoding="utf-8")
    vatc = str(Path(sys.executable).parent / "vatc")
    start = time.perf_counter()
    shown = subprocess.run([vatc, "scenario", "show", str(path)], capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout == path.read_text(encoding="utf-8")
    assert elapsed < 5.0, elapsed  # the process start included; the show itself: < 1 s
    assert load_scenario(str(path), derive=False).model.n == 50
    # a key that is wrong is still refused by show
    bad = subprocess.run(
        [vatc, "scenario", "show", str(path), "--set", "initial.q=[0.0]"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "initial.q: expected an array of 50" in bad.stderr, bad.stderr
