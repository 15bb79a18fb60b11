"""CasADi symbolic dynamics of a serial arm, derived from its Lagrangian.

A planar arm (:class:`ArmDescription`, derivation below) or a spatial arm of revolute joints
from a URDF (:class:`~vatc.model.spatial.SpatialArmDescription`: M(q) and P(q) from
:mod:`vatc.model.spatial`, τ by its recursive Newton–Euler algorithm); C by the Christoffel
symbols of M and g = ∂P/∂q for both.

This is the one symbolic source of truth of vatc: the simulator, the verifier and the FMUs
all call the :class:`casadi.Function` objects built here.

Derivation (see ``docs/model.md``):

- Per link i, in the linear (base) parameters m_i, mlc_i = m_i lc_i, J_i = I_i + m_i lc_i²:
  T_i = ½ m_i |v_ji|² + mlc_i φ̇_i (v_ji · u⊥(φ_i)) + ½ J_i φ̇_i² and
  P_i = -m_i g·p_ji - mlc_i g·u(φ_i), with φ the absolute link angles, p_ji the position of
  joint i, v_ji its velocity, u(φ) = (cos φ, sin φ), u⊥(φ) = (-sin φ, cos φ). This is
  ½ m_i |ṗ_ci|² + ½ I_i φ̇_i² and -m_i g·p_ci written about the joint. A link whose mlc_i or
  J_i is unknown has (m_i, mlc_i, J_i) as symbols; for every other link mlc_i and J_i are
  the expressions m_i lc_i and I_i + m_i lc_i² of its physical symbols, so one derivation
  serves both.
- M(q) = ∂²T/∂q̇² (P2), C(q, q̇) from the Christoffel symbols of M (so that P1 holds),
  g(q) = ∂P/∂q.
- P5: τ(v, w, q) = M(q)v + C(q, w)w + g(q) is linear in the unknown parameters θ, so the
  regressor is Φ = ∂τ/∂θ and the known part Λ = τ|_{θ=0}; the identity τ = Φθ + Λ is exact.
  A choice of θ in which τ is not linear is rejected.

Every Function takes the parameters as inputs ``theta`` (unknown, in the order of
``ArmDescription.unknown``) and ``theta0`` (known, in the order of
``ArmDescription.known_names()``) so that the FMUs can expose them as FMI parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from vatc.errors import VatcInputError
from vatc.model.description import ArmDescription
from vatc.model.spatial import SpatialArmDescription, mass_matrix_and_potential
from vatc.model.spatial import inverse_dynamics as spatial_inverse_dynamics


@dataclass(frozen=True)
class _Symbols:
    q: ca.SX
    dq: ca.SX
    v: ca.SX
    w: ca.SX
    theta: ca.SX
    theta0: ca.SX
    params: dict  # parameter name -> SX scalar (an entry of theta or theta0)


class ManipulatorModel:
    """The symbolic model of one :class:`ArmDescription`.

    Functions (all ``casadi.Function`` with named inputs and outputs):

    ========================  ===========================================  ==========
    attribute                 inputs -> outputs                             paper
    ========================  ===========================================  ==========
    ``mass_matrix``           (q, theta, theta0) -> M                      (1), P2
    ``coriolis``              (q, dq, theta, theta0) -> C                  (1), P1
    ``gravity``               (q, theta, theta0) -> g                      (1), P4
    ``inverse_dynamics``      (q, dq, ddq, theta, theta0) -> tau           (1)
    ``forward_dynamics``      (q, dq, tau, theta, theta0) -> ddq           (1)
    ``regressor``             (v, w, q, theta0) -> Phi                     (9)
    ``known_part``            (v, w, q, theta0) -> Lambda                  (9)
    ``mass_matrix_dot``       (q, dq, theta, theta0) -> dM                 P1
    ========================  ===========================================  ==========
    """

    def __init__(self, description: ArmDescription | SpatialArmDescription):
        self.description = description
        self.n = description.n
        self.n_theta = description.n_theta
        self._sym = self._make_symbols()
        self._derive()

    # -- symbols -------------------------------------------------------------------------
    def _make_symbols(self) -> _Symbols:
        d = self.description
        n = d.n
        theta = ca.SX.sym("theta", d.n_theta)
        known = d.known_names()
        theta0 = ca.SX.sym("theta0", len(known))
        params = {name: theta[k] for k, name in enumerate(d.unknown)}
        params.update({name: theta0[k] for k, name in enumerate(known)})
        return _Symbols(
            q=ca.SX.sym("q", n),
            dq=ca.SX.sym("dq", n),
            v=ca.SX.sym("v", n),
            w=ca.SX.sym("w", n),
            theta=theta,
            theta0=theta0,
            params=params,
        )

    def _link(self, i: int) -> dict:
        """Link i (1-based) in its linear parameters: SX m, l, mlc (= m lc), J (= I + m lc²).

        Base symbols for a link parametrised by them, else expressions of m, lc, I.
        """
        p = self._sym.params
        assert isinstance(self.description, ArmDescription)  # a planar arm's links
        if i in self.description.base_links():
            return {f: p[f"{f}{i}"] for f in ("m", "l", "mlc", "J")}
        m, lc = p[f"m{i}"], p[f"lc{i}"]
        return {"m": m, "l": p[f"l{i}"], "mlc": m * lc, "J": p[f"I{i}"] + m * lc**2}

    def link_angles(self, q: ca.SX) -> list:
        """Absolute link angles φ(q): q itself, or cumulative sums for relative angles."""
        if self.description.angles == "absolute":
            return [q[i] for i in range(self.n)]
        phis, acc = [], 0
        for i in range(self.n):
            acc = acc + q[i]
            phis.append(acc)
        return phis

    # -- derivation ----------------------------------------------------------------------
    def _planar_energies(self) -> tuple[ca.SX, ca.SX]:
        """M(q) (= ∂²T/∂q̇²) and P(q) of a planar arm, in its linear parameters."""
        s = self._sym
        n = self.n
        q, dq = s.q, s.dq
        phi = self.link_angles(q)
        dphi = ca.jtimes(ca.vertcat(*phi), q, dq)
        grav, gravity_angle = self.description.gravity, self.description.gravity_angle

        links = [self._link(i + 1) for i in range(n)]
        kinetic = 0
        potential = 0
        for i in range(n):
            m, mlc, J = links[i]["m"], links[i]["mlc"], links[i]["J"]
            # Joint i moves with v_ji = Σ_{k<i} l_k φ̇_k u⊥(φ_k): ½ m_i |v_ji|² by the law of
            # cosines written out, and v_ji·u⊥(φ_i) = Σ_{k<i} l_k φ̇_k cos(φ_i − φ_k), each term
            # with its own coefficient so that M comes out in its textbook form.
            for k in range(i):
                l_k = links[k]["l"]
                kinetic += 0.5 * (m * l_k**2) * dphi[k] ** 2
                for j in range(k + 1, i):
                    c = ca.cos(phi[j] - phi[k])
                    kinetic += (m * l_k * links[j]["l"]) * c * dphi[k] * dphi[j]
                kinetic += (mlc * l_k) * ca.cos(phi[i] - phi[k]) * dphi[k] * dphi[i]
            kinetic += 0.5 * J * dphi[i] ** 2
            # g·p with gravity of magnitude g pointing at gravity_angle from the zero axis.
            height = sum(links[k]["l"] * ca.cos(phi[k] - gravity_angle) for k in range(i))
            potential += -m * grav * height - mlc * grav * ca.cos(phi[i] - gravity_angle)

        M = ca.hessian(kinetic, dq)[0]
        M = ca.substitute(M, dq, ca.SX.zeros(n))  # T is quadratic in q̇: M does not depend on it
        return M, potential

    def _derive(self) -> None:
        s = self._sym
        n = self.n
        q, dq = s.q, s.dq
        if isinstance(self.description, SpatialArmDescription):
            M, potential = mass_matrix_and_potential(self.description, q, s.params)
        else:
            M, potential = self._planar_energies()
        dM = [ca.reshape(ca.jacobian(ca.vec(M), q[i]), n, n) for i in range(n)]  # ∂M/∂q_i
        C = ca.SX.zeros(n, n)
        for k in range(n):
            for j in range(n):
                for i in range(n):
                    christoffel = 0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j])
                    C[k, j] += christoffel * dq[i]
        g = ca.gradient(potential, q)
        Mdot = sum((dM[i] * dq[i] for i in range(n)), ca.SX.zeros(n, n))

        self._M, self._C, self._g, self._Mdot = M, C, g, Mdot
        th, th0 = s.theta, s.theta0
        self.mass_matrix = ca.Function(
            "mass_matrix", [q, th, th0], [M], ["q", "theta", "theta0"], ["M"]
        )
        self.coriolis = ca.Function(
            "coriolis", [q, dq, th, th0], [C], ["q", "dq", "theta", "theta0"], ["C"]
        )
        self.gravity = ca.Function("gravity", [q, th, th0], [g], ["q", "theta", "theta0"], ["g"])
        self.mass_matrix_dot = ca.Function(
            "mass_matrix_dot", [q, dq, th, th0], [Mdot], ["q", "dq", "theta", "theta0"], ["dM"]
        )
        ddq = ca.SX.sym("ddq", n)
        tau = self._tau(q, dq, ddq)
        self.inverse_dynamics = ca.Function(
            "inverse_dynamics",
            [q, dq, ddq, th, th0],
            [tau],
            ["q", "dq", "ddq", "theta", "theta0"],
            ["tau"],
        )
        tau_in = ca.SX.sym("tau", n)
        acc = ldl_solve(M, tau_in - self._tau(q, dq, ca.SX.zeros(n)))
        self.forward_dynamics = ca.Function(
            "forward_dynamics",
            [q, dq, tau_in, th, th0],
            [acc],
            ["q", "dq", "tau", "theta", "theta0"],
            ["ddq"],
        )
        self._derive_regressor()

    def _tau(self, q: ca.SX, dq: ca.SX, ddq: ca.SX) -> ca.SX:
        """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) as an expression of the given symbols.

        Planar arms: from the derived M, C (Christoffel) and g. Spatial arms: the same vector
        by the recursive Newton–Euler algorithm (:func:`vatc.model.spatial.inverse_dynamics`),
        O(n) instead of O(n³) operations.
        """
        if isinstance(self.description, SpatialArmDescription):
            return spatial_inverse_dynamics(self.description, q, dq, ddq, self._sym.params)
        s = self._sym
        C = ca.substitute(self._C, s.dq, dq)
        return ca.mtimes(self._M, ddq) + ca.mtimes(C, dq) + self._g

    def _derive_regressor(self) -> None:
        """P5, eq. (9): Φ = ∂τ/∂θ and Λ = τ|θ=0, with a check that τ is linear in θ."""
        s = self._sym
        v, w, q = s.v, s.w, s.q
        tau = self._tau(q, w, v)
        phi = ca.jacobian(tau, s.theta)
        unknown = self.description.unknown
        if ca.depends_on(phi, s.theta):
            # Name the parameters τ is not linear in on their own (∂Φ_k/∂θ_k ≠ 0, e.g. lc2
            # through lc2²); if none, the culprits are products of θ's (e.g. m2·lc2).
            own = [p for k, p in enumerate(unknown) if ca.depends_on(phi[:, k], s.theta[k])]
            culprits = own or [p for k, p in enumerate(unknown) if ca.depends_on(phi, s.theta[k])]
            raise VatcInputError(
                "unknown",
                "parameters in which the dynamics are linear (P5); "
                f"the dynamics are not linear in {', '.join(culprits)} with this choice "
                f"({', '.join(unknown)})",
                list(unknown),
            )
        absent = [p for k, p in enumerate(unknown) if not ca.depends_on(tau, s.theta[k])]
        if absent:
            # A zero column of Φ: no controller can estimate a parameter τ does not depend on.
            raise VatcInputError(
                "unknown",
                f"parameters the dynamics depend on; they do not depend on {', '.join(absent)}",
                list(unknown),
            )
        lam = ca.substitute(tau, s.theta, ca.SX.zeros(self.n_theta))
        self._phi, self._lam = phi, lam
        self.regressor = ca.Function(
            "regressor", [v, w, q, s.theta0], [phi], ["v", "w", "q", "theta0"], ["Phi"]
        )
        self.known_part = ca.Function(
            "known_part", [v, w, q, s.theta0], [lam], ["v", "w", "q", "theta0"], ["Lambda"]
        )

    # -- numeric conveniences with this description's parameter values --------------------
    @cached_property
    def theta(self) -> np.ndarray:
        """True values of the unknown parameters θ (read-only: ``model_of`` shares one model
        per description across the process; copy it to change it)."""
        return _read_only(self.description.theta())

    @cached_property
    def theta0(self) -> np.ndarray:
        """Values of the known parameters θ0 (read-only, as :attr:`theta`)."""
        return _read_only(self.description.theta0())

    def M(self, q: ArrayLike) -> np.ndarray:
        """M(q) with the description's parameters."""
        return np.array(self.mass_matrix(q, self.theta, self.theta0))

    def C(self, q: ArrayLike, dq: ArrayLike) -> np.ndarray:
        """C(q, q̇) (Christoffel) with the description's parameters."""
        return np.array(self.coriolis(q, dq, self.theta, self.theta0))

    def g(self, q: ArrayLike) -> np.ndarray:
        """g(q) with the description's parameters."""
        return np.array(self.gravity(q, self.theta, self.theta0)).ravel()

    def Phi(self, v: ArrayLike, w: ArrayLike, q: ArrayLike) -> np.ndarray:
        """The regressor Φ(v, w, q) of (9)."""
        return np.array(self.regressor(v, w, q, self.theta0))

    def Lambda(self, v: ArrayLike, w: ArrayLike, q: ArrayLike) -> np.ndarray:
        """The known part Λ(v, w, q, θ0) of (9)."""
        return np.array(self.known_part(v, w, q, self.theta0)).ravel()

    def tau(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> np.ndarray:
        """Inverse dynamics M q̈ + C q̇ + g with the description's parameters."""
        return np.array(self.inverse_dynamics(q, dq, ddq, self.theta, self.theta0)).ravel()

    def ddq(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """Forward dynamics q̈ = M⁻¹(τ - C q̇ - g)."""
        return np.array(self.forward_dynamics(q, dq, tau, self.theta, self.theta0)).ravel()

    def symbols(self) -> _Symbols:
        """The SX symbols the expressions are built on (for other derivations)."""
        return self._sym

    def expressions(self) -> dict:
        """The raw SX expressions: M, C (in q, dq), g, dM, Phi, Lambda (in v, w, q)."""
        return {
            "M": self._M,
            "C": self._C,
            "g": self._g,
            "dM": self._Mdot,
            "Phi": self._phi,
            "Lambda": self._lam,
        }


def ldl_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """x with M x = b for a symmetric positive definite M (P2), by M = L D Lᵀ unrolled in SX.

    No pivoting is needed for an SPD matrix; n³/6 products instead of the QR of ``ca.solve``
    (for the Panda's 7×7 M: 245 instructions on top of M against 819).
    """
    n = M.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    D: list[Any] = [None] * n
    for j in range(n):
        D[j] = M[j, j] - sum((L[j][k] ** 2 * D[k] for k in range(j)), 0)
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), 0)) / D[j]
    y: list[Any] = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), 0)
    x: list[Any] = [None] * n
    for i in range(n - 1, -1, -1):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), 0)
    return ca.vertcat(*x)


@lru_cache(maxsize=32)
def model_of(description: ArmDescription | SpatialArmDescription) -> ManipulatorModel:
    """The :class:`ManipulatorModel` of ``description``, derived once per process.

    The derivation is deterministic and the model is never changed after it, so every stage
    (scenario loading, simulation, verification, FMU export, co-simulation) shares one.
    """
    return ManipulatorModel(description)


def _read_only(values: object) -> np.ndarray:
    """A new float array that refuses writes (shared by every user of a cached model)."""
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out
