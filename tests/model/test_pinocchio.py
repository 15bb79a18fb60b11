"""The symbolic model against Pinocchio, an independent rigid-body implementation.

Each arm is rebuilt in Pinocchio (revolute joints about z, links along x, inertia about the
centre of mass, gravity in the plane) and M (crba), C q̇ + g (nonLinearEffects), g
(computeGeneralizedGravity), τ (rnea), Ṁ (C_pin + C_pinᵀ) and the P5 regressor Φ and known
part Λ are compared to 1e-9. Pinocchio uses relative joint angles; for vatc's absolute angles
q_rel = S q_abs, τ_abs = Sᵀ τ_rel, M_abs = Sᵀ M_rel S.

Φ from Pinocchio without finite differences: with lc and the rotational inertia fixed, τ
is affine in each mass and inertia, so Φ e_k = τ(θ + e_k) − τ(θ) exactly and Λ = τ(θ = 0);
the same through computeJointTorqueRegressor Y and Pinocchio's 10 standard inertial
parameters π (affine in θ): Φ e_k = Y (π(θ + e_k) − π(θ)).
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from vatc.errors import VatcInputError
from vatc.model import ArmDescription, Link, ManipulatorModel, paper_arm

pin = pytest.importorskip("pinocchio")

TOL = dict(rtol=1e-9, atol=1e-9)
STATES = 5


def random_arm(n: int, seed: int, angles: str, gravity_angle: float) -> ArmDescription:
    """Distributed masses (lc ≠ l, I > 0), random lengths, three unknowns among m and I."""
    rng = np.random.default_rng(seed)
    links = []
    for _ in range(n):
        length = rng.uniform(0.3, 1.5)
        links.append(
            Link(
                m=rng.uniform(0.5, 5.0),
                l=length,
                lc=rng.uniform(0.1, 0.9) * length,
                I=rng.uniform(0.01, 0.5),
            )
        )
    names = [f"m{i}" for i in range(1, n + 1)] + [f"I{i}" for i in range(1, n + 1)]
    unknown = tuple(str(x) for x in rng.choice(names, size=3, replace=False))
    return ArmDescription(
        links=tuple(links),
        angles=angles,
        gravity=9.81,
        gravity_angle=gravity_angle,
        unknown=unknown,
        name=f"random-{n}-{seed}-{angles}",
    )


def _relative(d: ArmDescription, angles: str) -> ArmDescription:
    return ArmDescription(d.links, angles, d.gravity, d.gravity_angle, d.unknown, d.name)


CASES = {
    "paper-hanging": paper_arm("hanging"),
    "paper-upright": paper_arm("upright"),
    "paper-hanging-relative": _relative(paper_arm("hanging"), "relative"),
    "random3-absolute": random_arm(3, 11, "absolute", 0.0),
    "random3-relative": random_arm(3, 12, "relative", math.pi),
    "random4-absolute": random_arm(4, 13, "absolute", 2.1),
    "random4-relative": random_arm(4, 14, "relative", -0.7),
}


def pin_model(d: ArmDescription, values: dict[str, float]) -> pin.Model:
    """Pinocchio model of the arm with parameter ``values`` (masses may be 0 here)."""
    model = pin.Model()
    parent, offset = 0, 0.0
    for i in range(1, d.n + 1):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        inertia_c = values[f"I{i}"] * np.eye(3)  # only Izz acts in the plane
        inertia = pin.Inertia(values[f"m{i}"], np.array([values[f"lc{i}"], 0.0, 0.0]), inertia_c)
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        parent, offset = joint, values[f"l{i}"]
    # gravity_angle: gravity points at this angle from the zero axis (x, the links at q = 0).
    model.gravity.linear = d.gravity * np.array(
        [math.cos(d.gravity_angle), math.sin(d.gravity_angle), 0.0]
    )
    return model


def angle_map(d: ArmDescription) -> np.ndarray:
    """S with q_rel = S q: the identity, or differences of absolute angles."""
    S = np.eye(d.n)
    if d.angles == "absolute":
        S -= np.eye(d.n, k=-1)
    return S


class PinArm:
    """Pinocchio's quantities in vatc's coordinates."""

    def __init__(self, d: ArmDescription, values: dict[str, float] | None = None):
        self.d = d
        self.values = dict(values or d.parameter_values())
        self.model = pin_model(d, self.values)
        self.data = self.model.createData()
        self.S = angle_map(d)

    def M(self, q):
        Mr = pin.crba(self.model, self.data, self.S @ q)
        Mr = np.triu(Mr) + np.triu(Mr, 1).T  # crba fills the upper triangle
        return self.S.T @ Mr @ self.S

    def nle(self, q, dq):
        return self.S.T @ pin.nonLinearEffects(self.model, self.data, self.S @ q, self.S @ dq)

    def g(self, q):
        return self.S.T @ pin.computeGeneralizedGravity(self.model, self.data, self.S @ q)

    def tau(self, q, dq, ddq):
        S = self.S
        return S.T @ pin.rnea(self.model, self.data, S @ q, S @ dq, S @ ddq)

    def dM(self, q, dq):
        """Ṁ = C_pin + C_pinᵀ (Pinocchio's Coriolis matrix satisfies P1)."""
        Cr = pin.computeCoriolisMatrix(self.model, self.data, self.S @ q, self.S @ dq)
        return self.S.T @ (Cr + Cr.T) @ self.S

    def torque_regressor(self, q, dq, ddq):
        S = self.S
        Y = pin.computeJointTorqueRegressor(self.model, self.data, S @ q, S @ dq, S @ ddq)
        return S.T @ Y

    def dynamic_parameters(self):
        bodies = self.model.inertias[1:]  # inertias[0] is the universe
        return np.concatenate([inertia.toDynamicParameters() for inertia in bodies])


def with_values(d: ArmDescription, **changes: float) -> dict[str, float]:
    values = d.parameter_values()
    values.update(changes)
    return values


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def case(request):
    d = CASES[request.param]
    rng = np.random.default_rng(zlib.crc32(request.param.encode()))
    states = [
        (rng.uniform(-np.pi, np.pi, d.n), rng.uniform(-5, 5, d.n), rng.uniform(-20, 20, d.n))
        for _ in range(STATES)
    ]
    return d, ManipulatorModel(d), PinArm(d), states


def test_mass_matrix(case):
    d, model, arm, states = case
    for q, _, _ in states:
        np.testing.assert_allclose(model.M(q), arm.M(q), **TOL)


def test_coriolis_times_velocity_and_gravity(case):
    d, model, arm, states = case
    for q, dq, _ in states:
        np.testing.assert_allclose(model.C(q, dq) @ dq + model.g(q), arm.nle(q, dq), **TOL)
        np.testing.assert_allclose(model.g(q), arm.g(q), **TOL)


def test_inverse_dynamics(case):
    d, model, arm, states = case
    for q, dq, ddq in states:
        np.testing.assert_allclose(model.tau(q, dq, ddq), arm.tau(q, dq, ddq), **TOL)


def test_mass_matrix_derivative(case):
    d, model, arm, states = case
    for q, dq, _ in states:
        dM = np.array(model.mass_matrix_dot(q, dq, model.theta, model.theta0))
        np.testing.assert_allclose(dM, arm.dM(q, dq), **TOL)


def test_regressor_by_rnea_at_two_parameter_values(case):
    """Φ e_k = τ(θ + e_k) − τ(θ), Λ = τ(θ = 0): exact, τ is affine in masses and inertias."""
    d, model, arm, states = case
    base = arm
    zero = PinArm(d, with_values(d, **{p: 0.0 for p in d.unknown}))
    shifted = [PinArm(d, with_values(d, **{p: d.parameter_values()[p] + 1.0})) for p in d.unknown]
    for q, w, v in states:
        phi_pin = np.column_stack([s.tau(q, w, v) - base.tau(q, w, v) for s in shifted])
        np.testing.assert_allclose(model.Phi(v, w, q), phi_pin, **TOL)
        np.testing.assert_allclose(model.Lambda(v, w, q), zero.tau(q, w, v), **TOL)


def test_regressor_by_joint_torque_regressor(case):
    """Φ e_k = Y (π(θ + e_k) − π(θ)) with Pinocchio's standard inertial parameters π."""
    d, model, arm, states = case
    pi0 = PinArm(d, with_values(d, **{p: 0.0 for p in d.unknown})).dynamic_parameters()
    dpi = np.column_stack(
        [
            PinArm(d, with_values(d, **{p: d.parameter_values()[p] + 1.0})).dynamic_parameters()
            - arm.dynamic_parameters()
            for p in d.unknown
        ]
    )
    for q, w, v in states:
        Y = arm.torque_regressor(q, w, v)
        np.testing.assert_allclose(Y @ arm.dynamic_parameters(), arm.tau(q, w, v), **TOL)
        np.testing.assert_allclose(model.Phi(v, w, q), Y @ dpi, **TOL)
        np.testing.assert_allclose(model.Lambda(v, w, q), Y @ pi0, **TOL)


def test_gravity_direction_convention():
    """gravity_angle 0: the arm hangs at q = 0 (g = 0 there, restoring: g1 > 0 for q1 > 0)."""
    d = paper_arm("hanging")
    arm = PinArm(d)
    np.testing.assert_allclose(arm.g(np.zeros(2)), 0.0, atol=1e-12)
    small = np.array([0.1, 0.1])
    assert ManipulatorModel(d).g(small)[0] > 0
    np.testing.assert_allclose(ManipulatorModel(d).g(small), arm.g(small), **TOL)


# -- base (linear) parameters: m, mlc = m lc, J = I + m lc² -------------------------------
# computeJointTorqueRegressor is exactly in these: per body its columns are m, m c (3) and the
# inertia about the body frame origin (6: xx, xy, yy, xz, yz, zz). With the frame at joint i
# and link i along x, the planar arm's columns are m, m c_x = mlc and I_zz = J.
BASE_COLUMN = {"m": 0, "mlc": 1, "J": 9}


def base_columns(names: list[str]) -> list[int]:
    """Columns of Pinocchio's Y for base parameter names such as ``mlc2``."""
    cols = []
    for name in names:
        f = name.rstrip("0123456789")
        cols.append(10 * (int(name[len(f) :]) - 1) + BASE_COLUMN[f])
    return cols


def all_base(n: int) -> list[str]:
    return [f"{f}{i}" for i in range(1, n + 1) for f in ("m", "mlc", "J")]


BASE_CASES = {
    "random3-absolute": random_arm(3, 31, "absolute", 0.4),
    "random3-relative": random_arm(3, 32, "relative", -2.0),
}


@pytest.fixture(scope="module", params=list(BASE_CASES), ids=list(BASE_CASES))
def base_case(request):
    """θ = every base parameter but m1 (τ does not depend on m1: joint 1 is fixed)."""
    d0 = BASE_CASES[request.param]
    d = ArmDescription(d0.links, d0.angles, d0.gravity, d0.gravity_angle, tuple(all_base(3)[1:]))
    rng = np.random.default_rng(zlib.crc32(request.param.encode()))
    states = [
        (rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3), rng.uniform(-20, 20, 3))
        for _ in range(STATES)
    ]
    return d, ManipulatorModel(d), PinArm(d0), states


def test_base_regressor_is_pinocchio_joint_torque_regressor(base_case):
    d, model, arm, states = base_case
    cols = base_columns(list(d.unknown))
    for q, w, v in states:
        Y = arm.torque_regressor(q, w, v)
        np.testing.assert_allclose(model.Phi(v, w, q), Y[:, cols], rtol=0, atol=1e-9)
        # Every inertial parameter is in θ: Λ = 0, and Φθ is Pinocchio's τ.
        np.testing.assert_allclose(model.Lambda(v, w, q), 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(model.Phi(v, w, q) @ model.theta, arm.tau(q, w, v), **TOL)


def test_base_theta_values_are_pinocchio_inertial_parameters(base_case):
    d, model, arm, _ = base_case
    pi = arm.dynamic_parameters()
    np.testing.assert_allclose(model.theta, pi[base_columns(list(d.unknown))], rtol=1e-14)


def test_m1_of_a_base_link_is_rejected_like_pinocchio_column_zero(base_case):
    """m1 has a zero column in Pinocchio's Y, and vatc refuses it as a parameter τ lacks."""
    d, _, arm, states = base_case
    for q, w, v in states:
        assert np.max(np.abs(arm.torque_regressor(q, w, v)[:, 0])) < 1e-12
    with pytest.raises(VatcInputError, match="do not depend on m1"):
        ManipulatorModel(
            ArmDescription(d.links, d.angles, d.gravity, d.gravity_angle, tuple(all_base(3)))
        )


def test_mixed_parametrisation_against_pinocchio():
    """θ = (m2 physical, J1 base): Φ's m2 column is Y (∂π/∂m2) = Y_m2 + lc2 Y_mcx2 + lc2² Y_Izz2."""
    d0 = random_arm(3, 33, "absolute", 1.3)
    d = ArmDescription(d0.links, d0.angles, d0.gravity, d0.gravity_angle, ("m2", "J1"))
    model, arm = ManipulatorModel(d), PinArm(d0)
    lc2 = d.links[1].lc
    rng = np.random.default_rng(33)
    for _ in range(STATES):
        q, w, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5, 5, 3), rng.uniform(-20, 20, 3)
        Y = arm.torque_regressor(q, w, v)
        m2, mlc2, J2, J1 = (Y[:, c] for c in base_columns(["m2", "mlc2", "J2", "J1"]))
        expected = np.column_stack([m2 + lc2 * mlc2 + lc2**2 * J2, J1])
        np.testing.assert_allclose(model.Phi(v, w, q), expected, **TOL)
        np.testing.assert_allclose(
            model.Phi(v, w, q) @ model.theta + model.Lambda(v, w, q), arm.tau(q, w, v), **TOL
        )
