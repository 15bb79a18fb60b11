"""The interval interpreter on a URDF arm's model: enclosures hold, symmetries are found.

Nothing in it may assume planar joints: the spatial M(q) is a product of rotations about
arbitrary axes (sin and cos of each q_i, not of differences of angles).
"""

from __future__ import annotations

import numpy as np
import pytest

from vatc.model import model_of
from vatc.model.spatial import SpatialArmDescription
from vatc.verification import intervals as iv

pytest.importorskip("pinocchio")  # the test extra brings example-robot-data with it

UR5 = {
    "urdf": "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
    "base_link": "base_link",
    "tip_link": "tool0",
    "unknown": ["m3", "m6"],
}


@pytest.fixture(scope="module")
def ur5():
    return model_of(SpatialArmDescription.from_mapping(UR5))


def test_mass_matrix_and_gravity_enclosures(ur5):
    """Every sampled M(q), g(q) of a box lies inside the interval result over that box."""
    rng = np.random.default_rng(5)
    n, boxes = ur5.n, 8
    centre = rng.uniform(-np.pi, np.pi, (n, boxes))
    lo, hi = centre - 0.2, centre + 0.2
    th, th0 = iv.point(ur5.theta), iv.point(ur5.theta0)
    ((m_lo, m_hi),) = iv.IntervalFunction(ur5.mass_matrix)((lo, hi), th, th0)
    ((g_lo, g_hi),) = iv.IntervalFunction(ur5.gravity)((lo, hi), th, th0)
    for _ in range(50):
        q = lo + (hi - lo) * rng.uniform(size=(n, boxes))
        for b in range(boxes):
            M = ur5.M(q[:, b]).ravel(order="F")
            g = ur5.g(q[:, b])
            assert np.all(m_lo[:, b] <= M) and np.all(M <= m_hi[:, b])
            assert np.all(g_lo[:, b] <= g) and np.all(g <= g_hi[:, b])
    # not trivially wide: ±0.2 rad boxes give at most 4.0 kg m² here (M up to 4.7 kg m²); the
    # same M as Σ m J_vᵀJ_v + ... with base-frame Jacobians (q_1 and the base rotation kept)
    # gave 34, with body-frame Jacobians 5.6
    assert float(np.max(m_hi - m_lo)) < 5.0


def test_first_joint_is_irrelevant_to_M(ur5):
    """The UR5's first axis is vertical: M does not depend on q_1, and the pass finds it."""
    assert iv.invariant_coordinates(ur5.mass_matrix, 0, range(ur5.n)) == [0]
    q = np.array([0.3, -1.0, 1.2, 0.4, -0.7, 2.0])
    np.testing.assert_allclose(ur5.M(q), ur5.M(q + [1.1, 0, 0, 0, 0, 0]), atol=1e-12)
