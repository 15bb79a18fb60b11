"""ArmDescription: parameters by name, and bad input naming the field."""

from __future__ import annotations

import math

import pytest

from vatc.errors import VatcInputError
from vatc.model import ArmDescription, Link, paper_arm


def test_paper_arm_values():
    d = paper_arm()
    assert d.parameter_values() == {
        "m1": 1.0, "l1": 1.0, "lc1": 1.0, "I1": 0.0,
        "m2": 10.0, "l2": 1.0, "lc2": 1.0, "I2": 0.0,
    }  # fmt: skip
    assert d.theta() == [10.0]
    assert d.known_names() == ("m1", "l1", "lc1", "I1", "l2", "lc2", "I2")
    assert paper_arm("upright").gravity_angle == math.pi
    assert d.with_parameters(m1=1.1).links[0].m == 1.1


def test_link_shapes():
    rod = Link.uniform_rod(3.0, 2.0)
    assert (rod.lc, rod.I) == (1.0, 1.0)
    tip = Link.point_mass_at_tip(2.0, 0.5)
    assert (tip.lc, tip.I) == (0.5, 0.0)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(m=0.0, l=1.0, lc=0.5), "m"),
        (dict(m=-1.0, l=1.0, lc=0.5), "m"),
        (dict(m=1.0, l=0.0, lc=0.5), "l"),
        (dict(m=1.0, l=-2.0, lc=0.5), "l"),
        (dict(m=math.nan, l=1.0, lc=0.5), "m"),
        (dict(m=1.0, l=math.inf, lc=0.5), "l"),
        (dict(m=1.0, l=1.0, lc=math.nan), "lc"),
        (dict(m=1.0, l=1.0, lc=0.5, I=-0.1), "I"),
        (dict(m="1", l=1.0, lc=0.5), "m"),
    ],
)
def test_bad_link(kwargs, field):
    with pytest.raises(VatcInputError) as err:
        Link(**kwargs)
    assert err.value.field == field


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(unknown=("m3",)), "unknown"),
        (dict(unknown=("mass2",)), "unknown"),
        (dict(unknown=("m2", "m2")), "unknown"),
        (dict(unknown=()), "unknown"),
        (dict(angles="polar"), "angles"),
        (dict(gravity=-9.81), "gravity"),
        (dict(gravity_angle=math.nan), "gravity_angle"),
    ],
)
def test_bad_arm(kwargs, field):
    with pytest.raises(VatcInputError) as err:
        ArmDescription(links=paper_arm().links, **kwargs)
    assert err.value.field == field


def test_bad_parameter_name_in_with_parameters():
    with pytest.raises(VatcInputError) as err:
        paper_arm().with_parameters(m7=1.0)
    assert err.value.field == "parameter"
    with pytest.raises(VatcInputError) as err:
        paper_arm().with_parameters(m1=0.0)
    assert err.value.field == "m"


def test_bad_gravity_direction_of_paper_arm():
    with pytest.raises(VatcInputError) as err:
        paper_arm("sideways")
    assert err.value.field == "gravity_direction"


GOOD = {"links": [{"m": 1.0, "l": 1.0, "shape": "point_mass_at_tip"}, {"m": 2, "l": 1, "lc": 0.5}]}


@pytest.mark.parametrize(
    "change, field",
    [
        ({"colour": "red"}, "model.colour"),
        ({"links": []}, "model.links"),
        ({"links": [{"m": 1.0, "shape": "uniform_rod"}]}, "model.links[1].l"),
        ({"links": [{"m": -1.0, "l": 1.0, "lc": 0.5}]}, "model.links[1].m"),
        ({"links": [{"m": 1.0, "l": 1.0}]}, "model.links[1].lc"),
        ({"links": [{"m": 1.0, "l": 1.0, "lc": 0.5, "mass": 2}]}, "model.links[1].mass"),
        ({"links": [{"m": 1.0, "l": 1.0, "shape": "cube"}]}, "model.links[1].shape"),
        ({"gravity_direction": "sideways"}, "model.gravity_direction"),
        ({"unknown": ["m9"]}, "model.unknown"),
        ({"unknown": "m2"}, "model.unknown"),
        ({"angles": "polar"}, "model.angles"),
    ],
)
def test_bad_model_table(change, field):
    data = {**GOOD, **change}
    with pytest.raises(VatcInputError) as err:
        ArmDescription.from_mapping(data, source="arm.toml")
    assert err.value.field == field
    assert str(err.value).startswith(f"arm.toml: {field}: expected")


def test_model_table_gravity_in_degrees():
    d = ArmDescription.from_mapping({**GOOD, "gravity_direction": 90})
    assert d.gravity_angle == pytest.approx(math.pi / 2)
