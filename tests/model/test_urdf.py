"""URDF arms against Pinocchio: M, C q̇, g, τ, the regressor Φθ + Λ and the lumped inertias.

Pinocchio (``buildModelFromUrdf``, fingers locked by ``buildReducedModel``) reads the same
URDF files with its own parser and computes the dynamics by its own recursive algorithms
(CRBA, RNEA, the joint-torque regressor), so agreement to 1e-9 checks the URDF reduction
(fixed joints merged, locked joints, lumped inertias), the kinematics and the Lagrangian
derivation at once. Three robots of ``example-robot-data``: UR5 (6 revolute), Panda (7
revolute, prismatic fingers locked) and Kinova Jaco (6, continuous joints: Pinocchio's (cos, sin)
coordinates).
"""

from __future__ import annotations

import numpy as np
import pytest

from vatc.errors import VatcInputError
from vatc.model import model_of
from vatc.model.checks import run_checks
from vatc.model.spatial import SpatialArmDescription, parameter_name
from vatc.model.urdf import INERTIAL_FIELDS, resolve_urdf

pin = pytest.importorskip("pinocchio")

ROBOTS = {
    "ur5": {
        "urdf": "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
        "base_link": "base_link",
        "tip_link": "tool0",
        "unknown": ["m3", "wrist_3_link"],
    },
    "panda": {
        "urdf": "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
        "base_link": "panda_link0",
        "tip_link": "panda_hand",
        "locked": {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.01},
        "unknown": ["m4", "mc7_z", "I7_xy", "I2_zz"],
    },
    "kinova": {
        "urdf": "package://example-robot-data/robots/kinova_description/robots/kinova.urdf",
        "base_link": "j2s6s200_link_base",
        "tip_link": "j2s6s200_end_effector",
        "unknown": ["j2s6s200_link_6.m", "mc5_x", "I3_yy"],
    },
}
# Pinocchio's order of the ten dynamic parameters, as our field names
PIN_ORDER = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
SAMPLES = 25
TOL = 1e-9


@pytest.fixture(scope="session")
def robots():
    """name -> (description, model, pinocchio model), derived once per session."""
    out = {}
    for name, spec in ROBOTS.items():
        d = SpatialArmDescription.from_mapping(spec)
        full = pin.buildModelFromUrdf(str(resolve_urdf(spec["urdf"])))
        locked = spec.get("locked", {})
        q_ref = pin.neutral(full)
        for joint, value in locked.items():
            q_ref[full.joints[full.getJointId(joint)].idx_q] = value
        ids = [full.getJointId(j) for j in locked]
        reduced = pin.buildReducedModel(full, ids, q_ref) if ids else full
        out[name] = (d, model_of(d), reduced)
    return out


def _pin_q(pm, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration: a continuous joint is (cos q, sin q)."""
    out = np.zeros(pm.nq)
    for k in range(1, pm.njoints):
        j = pm.joints[k]
        if j.nq == 2:
            out[j.idx_q : j.idx_q + 2] = np.cos(q[j.idx_v]), np.sin(q[j.idx_v])
        else:
            out[j.idx_q] = q[j.idx_v]
    return out


def _pin_params(d: SpatialArmDescription, values: dict) -> np.ndarray:
    return np.array([values[parameter_name(f, k)] for k in range(1, d.n + 1) for f in PIN_ORDER])


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_dynamics_match_pinocchio(robots, name):
    """M (CRBA), C q̇ and τ (RNEA), g on random states; the joints in the same order."""
    d, m, pm = robots[name]
    pd = pm.createData()
    assert [pm.names[k] for k in range(1, pm.njoints)] == [j.name for j in d.joints]
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(SAMPLES):
        q = rng.uniform(-np.pi, np.pi, d.n)
        dq, ddq = rng.uniform(-3, 3, d.n), rng.uniform(-10, 10, d.n)
        pq = _pin_q(pm, q)
        M = pin.crba(pm, pd, pq)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(pm, pd, pq)
        c_dq = pin.rnea(pm, pd, pq, dq, np.zeros(d.n)) - g
        tau = pin.rnea(pm, pd, pq, dq, ddq)
        for ours, theirs in (
            (m.M(q), M),
            (m.g(q), g),
            (m.C(q, dq) @ dq, c_dq),
            (m.tau(q, dq, ddq), tau),
            # τ by RNEA in the model = its own M q̈ + C q̇ + g (Christoffel C)
            (m.M(q) @ ddq + m.C(q, dq) @ dq + m.g(q), tau),
        ):
            worst = max(worst, float(np.max(np.abs(ours - theirs))))
    assert worst < TOL


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_regressor_matches_pinocchio(robots, name):
    """Φθ + Λ = Y π at random θ, and each column of Φ is Pinocchio's regressor column."""
    d, m, pm = robots[name]
    pd = pm.createData()
    rng = np.random.default_rng(12)
    names = d.parameter_names()
    for _ in range(SAMPLES):
        q = rng.uniform(-np.pi, np.pi, d.n)
        w, v = rng.uniform(-3, 3, d.n), rng.uniform(-10, 10, d.n)
        Y = pin.computeJointTorqueRegressor(pm, pd, _pin_q(pm, q), w, v)
        theta = m.theta * rng.uniform(0.5, 1.5, m.n_theta) + rng.normal(0, 0.01, m.n_theta)
        values = dict(d.parameter_values())
        values.update(zip(d.unknown, theta, strict=True))
        expected = Y @ _pin_params(d, values)
        phi = m.Phi(v, w, q)
        np.testing.assert_allclose(phi @ theta + m.Lambda(v, w, q), expected, rtol=0, atol=TOL)
        for j, p in enumerate(d.unknown):
            field, k = next((f, k) for k in range(1, d.n + 1) for f in INERTIAL_FIELDS
                            if parameter_name(f, k) == p)  # fmt: skip
            col = 10 * (k - 1) + PIN_ORDER.index(field)
            np.testing.assert_allclose(phi[:, j], Y[:, col], rtol=0, atol=TOL)
    assert len(names) == 10 * d.n


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_lumped_inertias_match_pinocchio(robots, name):
    """The ten parameters of every body (fixed and locked links merged) are Pinocchio's."""
    d, _, pm = robots[name]
    values = d.parameter_values()
    for k in range(1, d.n + 1):
        ours = [values[parameter_name(f, k)] for f in PIN_ORDER]
        np.testing.assert_allclose(ours, pm.inertias[k].toDynamicParameters(), rtol=0, atol=1e-12)


def test_panda_properties_p1_p2_p5(robots):
    """P1 with the Christoffel C, P2, P5 and linearity for the 7-joint Panda."""
    _, m, _ = robots["panda"]
    results = run_checks(m, samples=50)
    assert all(r.holds for r in results), [(r.name, r.worst) for r in results]


def test_unknown_by_link_name(robots):
    d, _, _ = robots["ur5"]
    assert d.unknown == ("m3", *(parameter_name(f, 6) for f in INERTIAL_FIELDS))
    kin, _, _ = robots["kinova"]
    assert kin.unknown == ("m6", "mc5_x", "I3_yy")


def test_plant_parameters_physical(robots):
    d, _, _ = robots["ur5"]
    heavier = d.with_parameters(m6=0.3)
    assert heavier.parameter_values()["m6"] == 0.3
    with pytest.raises(VatcInputError, match="positive semi-definite"):
        d.with_parameters(I6_xx=-1.0)


# -- errors: one line naming the file and the element -----------------------------------------
LINK = (
    '<link name="{n}"><inertial><mass value="1"/><origin xyz="0 0 0.1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
)
CHAIN = ("j1 revolute base a", "j2 revolute a b")


def _joint(name, kind, parent, child, axis="0 0 1"):
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 0.2"/><axis xyz="{axis}"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )


def _urdf(tmp_path, *joints, links=("base", "a", "b")):
    body = "".join(LINK.format(n=n) for n in links) + "".join(joints)
    path = tmp_path / "arm.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="arm">{body}</robot>')
    return path


def _load(path, **model):
    spec = {"urdf": str(path), "base_link": "base", "tip_link": "b", "unknown": ["m2"], **model}
    return SpatialArmDescription.from_mapping(spec)


def test_small_urdf_relative_path(tmp_path):
    """A hand-written two-joint URDF; a relative urdf path is taken from the scenario folder."""
    _urdf(
        tmp_path,
        _joint("j1", "revolute", "base", "a"),
        _joint("j2", "continuous", "a", "b", "0 1 0"),
    )
    d = SpatialArmDescription.from_mapping(
        {"urdf": "arm.urdf", "base_link": "base", "tip_link": "b", "unknown": ["a.m"]},
        relative_to=tmp_path,
    )
    assert (d.n, d.unknown, [j.axis for j in d.joints]) == (2, ("m1",), [(0, 0, 1), (0, 1, 0)])


@pytest.mark.parametrize(
    "joints, model, match",
    [
        (("j1 revolute base a", "j2 prismatic a b"), {}, "arm.urdf: joint 'j2': expected revolute"),
        (("j1 floating base a", "j2 revolute a b"), {}, "arm.urdf: joint 'j1': expected revolute"),
        (
            ("j1 revolute base a", "j2 revolute a b", "j3 revolute base b"),
            {},
            "arm.urdf: link 'b': expected one parent joint .* closed chain",
        ),
        (
            ("j1 revolute base a", "j2 revolute a b", "j3 revolute a c"),
            {},
            "arm.urdf: joint 'j3': expected fixed, or locked",
        ),
        (CHAIN, {"tip_link": "z"}, "model.tip_link: expected a link of arm.urdf"),
        (CHAIN, {"locked": {"jx": 0}}, "model.locked: expected joints of arm.urdf"),
        (CHAIN, {"unknown": ["m9"]}, "model.unknown: expected parameter names"),
    ],
)  # fmt: skip
def test_errors_name_file_and_element(tmp_path, joints, model, match):
    links = ("base", "a", "b", "c")
    path = _urdf(tmp_path, *(_joint(*j.split()) for j in joints), links=links)
    with pytest.raises(VatcInputError, match=match) as err:
        _load(path, **model)
    assert "\n" not in str(err.value)


def test_locked_prismatic_branch_is_rigid(tmp_path):
    path = _urdf(
        tmp_path,
        _joint("j1", "revolute", "base", "a"),
        _joint("j2", "revolute", "a", "b"),
        _joint("finger", "prismatic", "a", "c"),
        links=("base", "a", "b", "c"),
    )
    d = _load(path, locked={"finger": 0.05})
    assert d.n == 2
    assert d.parameter_values()["m1"] == pytest.approx(2.0)  # link a + the locked finger c


def test_unparsable_urdf(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(VatcInputError, match="broken.urdf: urdf: expected a well-formed URDF"):
        _load(path)
    missing = tmp_path / "nope.urdf"
    with pytest.raises(VatcInputError, match="model.urdf: expected an existing URDF file"):
        _load(missing)
    with pytest.raises(VatcInputError, match="an installed package no-such-package"):
        _load("package://no-such-package/robot.urdf")
