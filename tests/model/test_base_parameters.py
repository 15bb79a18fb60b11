"""The base (linear) parametrisation: mlc{i} = m·lc and J{i} = I + m·lc² as θ names.

A link with mlc{i} or J{i} unknown is derived in (m, l, mlc, J); the others keep the physical
(m, l, lc, I). The paper arm (θ = [m2]) must be exactly as before: its Functions are compared
bit for bit with values recorded from the derivation before the base parametrisation existed.
Pinocchio's joint-torque regressor, which is in these parameters, is the oracle in
test_pinocchio.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vatc.errors import VatcInputError
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm
from vatc.model.checks import run_checks
from vatc.scenarios import load_scenario, scenario_text

LINKS3 = (Link(2.0, 0.8, 0.3, 0.05), Link(1.5, 0.6, 0.25, 0.03), Link(0.7, 0.5, 0.2, 0.02))


def arm3(unknown: tuple[str, ...], angles: str = "absolute") -> ArmDescription:
    return ArmDescription(LINKS3, angles, 9.81, 0.9, unknown)


# -- the paper arm is unchanged ---------------------------------------------------------------
# (q, w, v, theta) and, per state, M, C, g, Phi, Lambda (column-major) as computed by the
# derivation in physical symbols before this change (vatc at the physical-only dynamics.py).
PAPER_STATES = [
    ([0.7, -1.3], [2.5, -4.0], [30.0, -12.5], 7.25),
    ([-2.9, 3.1], [-9.5, 0.3], [-41.0, 47.5], 12.6),
    ([1.0, 0.1], [6.283185307179586, 0.0], [0.0, -39.47841760435743], 10.0),
]
PAPER_BEFORE = {
    "hanging": [
        [
            [8.25, -3.0170645649667827, -3.0170645649667827, 7.25],
            [0.0, -16.48101586121548, -26.369625377944768, 0.0],
            [52.13814797236443, -68.53066704233431],
            [56.07036979785194, -40.12001981301745],
            [36.31977551180175, -0.0],
        ],
        [
            [13.6, 12.09814561179461, 12.09814561179461, 12.6],
            [0.0, 33.446035134411424, 1.0561905831919396, 0.0],
            [-31.91968850641268, 5.139619360729305],
            [2.28620009114112, -16.676324166647486],
            [-43.34703591958917, 0.0],
        ],
        [
            [11.0, 6.216099682706644, 6.216099682706644, 10.0],
            [0.0, -49.21788129289795, 0.0, 0.0],
            [90.80313397062012, 9.793658173053842],
            [-16.285347553455196, -69.42355864605659],
            [8.254830360965466, -0.0],
        ],
    ],
    "upright": [
        [
            [8.25, -3.0170645649667827, -3.0170645649667827, 7.25],
            [0.0, -16.48101586121548, -26.369625377944768, 0.0],
            [-52.13814797236445, 68.5306670423343],
            [43.430818774248436, -21.215008215132123],
            [23.68022448819825, -0.0],
        ],
        [
            [13.6, 12.09814561179461, 12.09814561179461, 12.6],
            [0.0, 33.446035134411424, 1.0561905831919396, 0.0],
            [31.919688506412637, -5.13961936072929],
            [6.980271930319452, -17.492136763588643],
            [-38.65296408041083, 0.0],
        ],
        [
            [11.0, 6.216099682706644, 6.216099682706644, 10.0],
            [0.0, -49.21788129289795, 0.0, 0.0],
            [-90.80313397062014, -9.793658173053863],
            [-32.79500827538613, -71.38229028066736],
            [-8.254830360965466, -0.0],
        ],
    ],
}


@pytest.mark.parametrize("direction", ["hanging", "upright"])
def test_paper_arm_functions_identical_to_before(direction):
    """Bit for bit: M, C, g, Φ and Λ of θ = [m2] are those of the physical-only derivation."""
    d = paper_arm(direction)
    model = ManipulatorModel(d)
    assert d.base_links() == ()
    assert d.known_names() == ("m1", "l1", "lc1", "I1", "l2", "lc2", "I2")
    for (q, w, v, th), before in zip(PAPER_STATES, PAPER_BEFORE[direction], strict=True):
        now = [
            model.mass_matrix(q, th, model.theta0),
            model.coriolis(q, w, th, model.theta0),
            model.gravity(q, th, model.theta0),
            model.regressor(v, w, q, model.theta0),
            model.known_part(v, w, q, model.theta0),
        ]
        for x, y in zip(now, before, strict=True):
            assert np.array(x).ravel(order="F").tolist() == y


def test_paper_mass_matrix_printout_is_textbook():
    """M = [[m2 l1² + (I1 + m1 lc1²), m2 lc2 l1 c21], [., I2 + m2 lc2²]], nothing more."""
    M = str(ManipulatorModel(paper_arm()).expressions()["M"])
    assert M == (
        "@1=(((theta*theta0_5)*theta0_1)*cos((q_1-q_0))), \n"
        "[[((theta*sq(theta0_1))+(theta0_3+(theta0_0*sq(theta0_2)))), @1], \n"
        " [@1, (theta0_6+(theta*sq(theta0_5)))]]"
    )


# -- names, values, validation ------------------------------------------------------------------
def test_base_link_names_and_values():
    d = arm3(("mlc2", "J2", "m3"))
    assert d.base_links() == (2,)
    assert d.parameter_names() == (
        "m1", "l1", "lc1", "I1", "m2", "l2", "mlc2", "J2", "m3", "l3", "lc3", "I3",
    )  # fmt: skip
    assert d.known_names() == ("m1", "l1", "lc1", "I1", "m2", "l2", "l3", "lc3", "I3")
    values = d.parameter_values()
    assert values["mlc2"] == 1.5 * 0.25
    assert values["J2"] == 0.03 + 1.5 * 0.25**2
    assert d.theta() == [values["mlc2"], values["J2"], 0.7]
    assert d.theta0() == [values[p] for p in d.known_names()]


def test_mixed_choice_names_and_checks():
    """m2 physical with J1 base: link 1 in (m, l, mlc, J), link 2 in (m, l, lc, I)."""
    d = arm3(("m2", "J1"))
    assert d.base_links() == (1,)
    assert d.known_names()[:5] == ("m1", "l1", "mlc1", "l2", "lc2")
    res = {r.name: r for r in run_checks(ManipulatorModel(d), samples=200, seed=4)}
    assert res["P5"].worst < 1e-10 and res["linearity"].worst < 1e-10
    assert res["linearity"].detail == "d Phi/d theta: 0 structural non-zeros"


@pytest.mark.parametrize("angles", ["absolute", "relative"])
def test_all_base_parameters_p5_and_linearity(angles):
    """θ = every base parameter τ depends on (all but m1): P1, P5, linearity to 1e-10."""
    unknown = tuple(f"{f}{i}" for i in range(1, 4) for f in ("m", "mlc", "J"))[1:]
    res = {r.name: r for r in run_checks(ManipulatorModel(arm3(unknown, angles)), 300, 5)}
    assert all(r.holds for r in res.values())
    assert res["P1"].worst < 1e-10
    assert res["P5"].worst < 1e-10
    assert res["linearity"].worst < 1e-10
    assert res["linearity"].detail == "d Phi/d theta: 0 structural non-zeros"


@pytest.mark.parametrize("angles", ["absolute", "relative"])
def test_base_and_physical_symbols_give_the_same_dynamics(angles):
    """The same arm, each link once in base symbols: M, C, g, τ agree with the physical ones."""
    physical = ManipulatorModel(arm3(("m1", "m2", "m3"), angles))
    base = ManipulatorModel(arm3(("mlc1", "J2", "mlc3"), angles))
    rng = np.random.default_rng(6)
    for _ in range(10):
        q, dq, ddq = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3), rng.uniform(-9, 9, 3)
        np.testing.assert_allclose(base.M(q), physical.M(q), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(base.C(q, dq), physical.C(q, dq), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(base.g(q), physical.g(q), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(
            base.tau(q, dq, ddq), physical.tau(q, dq, ddq), rtol=1e-13, atol=1e-12
        )


def test_physical_choice_still_rejected_when_not_linear():
    with pytest.raises(VatcInputError, match="not linear in lc2"):
        ManipulatorModel(arm3(("lc2",)))


@pytest.mark.parametrize(
    "unknown, named",
    [
        (("lc2", "J2"), ("lc2", "J2")),
        (("mlc2", "I2"), ("I2", "mlc2")),
        (("m1", "I3", "lc3", "mlc3"), ("I3", "lc3", "mlc3")),
    ],
)
def test_physical_and_base_of_one_link_rejected(unknown, named):
    with pytest.raises(VatcInputError) as err:
        arm3(unknown)
    assert err.value.field == "unknown"
    for p in named:
        assert p in err.value.expected
    assert "not both" in err.value.expected


@pytest.mark.parametrize("unknown", [("mlc4",), ("J0",), ("Jx",), ("mlc",)])
def test_bad_base_names(unknown):
    with pytest.raises(VatcInputError) as err:
        arm3(unknown)
    assert err.value.field == "unknown"


def test_with_parameters_on_a_base_link_holds_m_mlc_j():
    d = arm3(("mlc2", "J2"))
    before = d.parameter_values()
    heavier = d.with_parameters(m2=3.0).parameter_values()
    assert heavier["m2"] == 3.0
    assert heavier["mlc2"] == pytest.approx(before["mlc2"], rel=1e-15)
    assert heavier["J2"] == pytest.approx(before["J2"], rel=1e-15)
    moved = d.with_parameters(mlc2=0.5, J2=0.4)
    assert moved.links[1].lc == pytest.approx(0.5 / 1.5, rel=1e-15)
    assert moved.links[1].I == pytest.approx(0.4 - 0.5**2 / 1.5, rel=1e-15)
    assert d.with_parameters(l2=0.9).links[1] == Link(1.5, 0.9, 0.25, 0.03)
    assert d.with_parameters().links == d.links


@pytest.mark.parametrize(
    "unknown, change, field",
    [
        (("mlc2", "J2"), {"J2": 0.01}, "J"),  # J < mlc²/m: negative inertia about the CoM
        (("mlc2", "J2"), {"mlc2": math.nan}, "mlc"),
        (("mlc2", "J2"), {"m2": 0.0}, "m"),
        (("mlc2", "J2"), {"lc2": 0.3}, "parameter"),  # not a parameter of a base link
        (("m2",), {"J2": 0.3}, "parameter"),  # nor J2 of a physical one
    ],
)
def test_with_parameters_bad_input(unknown, change, field):
    with pytest.raises(VatcInputError) as err:
        arm3(unknown).with_parameters(**change)
    assert err.value.field == field


# -- TOML ---------------------------------------------------------------------------------------
def test_toml_with_base_unknowns_loads(tmp_path):
    """unknown = ["mlc2", "J2"] in the paper's scenario; plant deviations in base names."""
    _, text = scenario_text("paper")
    text = (
        text.replace('unknown = ["m2"]', 'unknown = ["mlc2", "J2"]')
        .replace("gamma = [2.0]", "gamma = [2.0, 2.0]")
        .replace("theta_hat = [7.0]", "theta_hat = [7.0, 7.0]")
    )
    text += "\n[plant]\nparameters = { mlc2 = 11.0, J2 = 13.0 }\n"
    path = tmp_path / "base.toml"
    path.write_text(text)
    scenario = load_scenario(str(path))
    assert scenario.model.unknown == ("mlc2", "J2")
    model = ManipulatorModel(scenario.model)
    np.testing.assert_array_equal(model.theta, [10.0, 10.0])  # point mass: m l, m l²
    plant = scenario.plant_model().parameter_values()
    assert (plant["mlc2"], plant["J2"]) == pytest.approx((11.0, 13.0), rel=1e-15)
    # Same physics as the paper arm: M agrees with θ = [m2].
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(model.M(q), ManipulatorModel(paper_arm()).M(q), rtol=1e-15)


def test_toml_physical_and_base_of_one_link_names_the_field():
    data = {"links": [{"m": 1.0, "l": 1.0, "lc": 0.5}], "unknown": ["lc1", "J1"]}
    with pytest.raises(VatcInputError) as err:
        ArmDescription.from_mapping(data, source="arm.toml")
    assert err.value.field == "model.unknown"
    assert str(err.value).startswith("arm.toml: model.unknown: expected either lc1 or J1")


@pytest.mark.parametrize("angles", ["absolute", "relative"])
def test_base_columns_of_masses_are_combinations(angles):
    """Φ_{m_i} = Φ_{m_(i−1)} + l_(i−1) Φ_{mlc_(i−1)} + l_(i−1)² Φ_{J_(i−1)} (Φ_{m1} = 0).

    Link i's mass moves with joint i, the tip of link i−1; so the 8 base columns of a
    3-link arm span 6 dimensions: θ is linear but not identifiable in every direction.
    """
    unknown = tuple(f"{f}{i}" for i in range(1, 4) for f in ("m", "mlc", "J"))[1:]
    model = ManipulatorModel(arm3(unknown, angles))
    rng = np.random.default_rng(7)
    stacked = []
    for _ in range(20):
        q, w, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3), rng.uniform(-20, 20, 3)
        phi = model.Phi(v, w, q)
        stacked.append(phi)
        col = dict(zip(unknown, phi.T, strict=True)) | {"m1": np.zeros(3)}
        for i in (2, 3):
            length = LINKS3[i - 2].l
            expected = col[f"m{i - 1}"] + length * col[f"mlc{i - 1}"] + length**2 * col[f"J{i - 1}"]
            np.testing.assert_allclose(col[f"m{i}"], expected, rtol=0, atol=1e-12)
    assert np.linalg.matrix_rank(np.vstack(stacked)) == 6
