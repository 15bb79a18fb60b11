"""The constants of P2–P4 in closed form for planar arms with absolute angles.

Structure. With absolute angles every centre of mass of a planar chain is a sum of rotated
link vectors, so the kinetic energy has one cosine per pair of links
(:meth:`vatc.model.dynamics.ManipulatorModel._planar_energies`) and

    M_ij(q) = H_ij cos(q_i − q_j),   H = M(0) (symmetric, positive definite),
    g_i(q)  = γ_i sin(q_i − φ_g),    γ_i = ∂g_i/∂q_i at q_i = φ_g (φ_g: gravity angle).

Both are read off the model's own CasADi Functions (interval-evaluated at those points, so
H and γ are enclosures) and checked on each model at :data:`STRUCTURE_SAMPLES` random
configurations to :data:`STRUCTURE_RTOL` (:func:`planar_structure` returns None where they
do not hold, and the caller falls back to the q-box method). With c = cos q, s = sin q and
D_c = diag(c), D_s = diag(s): M(q) = D_c H D_c + D_s H D_s. Then, for unit x, y, z, u:

- λm{M}, λM{M} (3): xᵀM(q)x = |D_c x|²_H + |D_s x|²_H and |D_c x|² + |D_s x|² = 1, so
  λmin(H) ≤ xᵀMx ≤ λmax(H), both reached at q = 0 (M(0) = H).
- αM (4): Σ_k z_k ∂_k M = D_c A D_s − D_s A D_c with A = [D_z, H] (A_ij = (z_i − z_j) H_ij,
  antisymmetric); by Cauchy–Schwarz |xᵀ(·)y| ≤ σmax(A), and with x = y = |v|, q = arg v for
  the eigenvector A v = iσ v the value is σmax(A). So αM = sup over unit z of σmax(A(z)):
  one unit vector instead of three, and σmax(A(z)) is convex and 1-homogeneous in z: the
  branch and bound of :class:`SphereCaps` over cones of z bounds it by its values at
  vertices, with no remainder term.
- c1 (5): the Christoffel symbols of this M give C(q, y) = −K(q) D_y with
  K_ij = −H_ij sin(q_i − q_j), so C(q, y)z = −K (y∘z); {y∘z} is the unit ℓ1 ball, hence
  c1 = max_j sup_q ‖K e_j‖ = max_j (Σ_{i≠j} H_ij²)^½, reached at y = z = e_j and
  q_i − q_j = π/2 for every i ≠ j.
- c2 (7): ∂(C(q, y)z)/∂q·u = −[D_u, K'](y∘z), K'_ij = −H_ij cos(q_i − q_j), so
  c2 = max_j sup_u (Σ_i (u_i − u_j)² H_ij²)^½ = max_j λmax(Q_j)^½ with
  Q_j = Σ_{i≠j} H_ij² (e_i − e_j)(e_i − e_j)ᵀ, reached at q = 0, y = z = e_j.
- cg (8): ∂g/∂q = diag(γ_i cos(q_i − φ_g)), so cg = max_i |γ_i|, reached at q_i = φ_g.

Relative angles (q_k measured from link k − 1) are the same arm in the coordinates p = Lq
(absolute angles, L lower triangular of ones), so g_rel(q) = Lᵀ g_abs(Lq) and
∂g_rel/∂q = Lᵀ diag(γ cos(p − φ_g)) L: cg = sup over unit x of |Σ_k γ_k cos(p_k − φ_g)
(Lx)_k²| = λmax(Lᵀ |Γ| L), Γ = diag(γ), reached where cos(p_k − φ_g) = sign γ_k (p ranges
over every configuration as q does) and x is the top eigenvector (:func:`relative_gravity`,
:func:`relative_c_g_bound`; M has no such closed form there, the other constants keep the
trig q-box method).

Rounding: H's and γ's enclosure radii enter by Weyl (‖ΔH‖₂ for λ, 2‖ΔH‖₂ for αM) or by
monotonicity (c1, c2 use |H| + ΔH, cg |γ| + Δγ); LAPACK's eigenvalues get the margin of
:func:`.matrix_bounds.rounding_margin`; sums are rounded up.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vatc.model import ArmDescription, ManipulatorModel
from vatc.verification import intervals as iv
from vatc.verification.branch_bound import ATOL, search
from vatc.verification.matrix_bounds import lower_value
from vatc.verification.tensor_norm import functional_upper, norm_bound, rounding_margin

STRUCTURE_SAMPLES = 64  # random configurations at which the structure is checked
STRUCTURE_RTOL = 1e-12  # relative to max |H| (or max |γ|)
_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class PlanarStructure:
    """H and γ of the module docstring, as enclosures (midpoint, radius)."""

    h: np.ndarray
    h_radius: np.ndarray
    gamma: np.ndarray
    gamma_radius: np.ndarray
    gravity_angle: float

    @property
    def n(self) -> int:
        return self.h.shape[0]


@dataclass(frozen=True)
class ClosedForm:
    """A certified value and a witness: the configuration and unit vectors reaching it.

    ``units`` are in the order of the constant's scalar objective (``constants.objectives``).
    """

    certified: float
    q: np.ndarray
    units: tuple[np.ndarray, ...]
    boxes: int = 0
    converged: bool = True
    method: str = "closed form"


def planar_structure(model: ManipulatorModel) -> PlanarStructure | None:
    """H and γ of a planar arm with absolute angles, or None where the structure fails."""
    found = _functions(model, "absolute")
    if found is None:
        return None
    m_fn, dg_fn, p_value, angle = found
    n = model.n
    h_lo, h_hi = _enclose(m_fn, np.zeros(n), p_value, n)
    dg_lo, dg_hi = _enclose(dg_fn, np.full(n, angle), p_value, n)
    h, h_rad = _mid_rad(h_lo, h_hi)
    h, h_rad = 0.5 * (h + h.T), np.maximum(h_rad, h_rad.T) + np.abs(h - h.T)
    gamma, gamma_rad = _mid_rad(np.diag(dg_lo), np.diag(dg_hi))
    if not structure_holds(m_fn, dg_fn, p_value, h, gamma, angle):
        return None
    return PlanarStructure(h, h_rad, gamma, gamma_rad, angle)


def _functions(
    model: ManipulatorModel, angles: str
) -> tuple[ca.Function, ca.Function, np.ndarray, float] | None:
    """vec M(q) and vec ∂g/∂q(q) as Functions of (q, parameters), the parameters' values and
    the gravity angle, for a planar arm with this angle convention (else None)."""
    description = model.description
    if not isinstance(description, ArmDescription) or description.angles != angles:
        return None
    q = ca.SX.sym("q", model.n)
    theta = ca.SX.sym("theta", model.n_theta)
    theta0 = ca.SX.sym("theta0", model.theta0.size)
    p = ca.vertcat(theta, theta0)
    p_value = np.concatenate([model.theta, model.theta0])
    m_fn = ca.Function("planar_M", [q, p], [ca.vec(model.mass_matrix(q, theta, theta0))])
    dg_fn = ca.Function(
        "planar_dg", [q, p], [ca.vec(ca.jacobian(model.gravity(q, theta, theta0), q))]
    )
    return m_fn, dg_fn, p_value, float(description.gravity_angle)


def structure_holds(
    m_fn: ca.Function,
    dg_fn: ca.Function,
    p_value: np.ndarray,
    h: np.ndarray,
    gamma: np.ndarray,
    gravity_angle: float,
    samples: int = STRUCTURE_SAMPLES,
) -> bool:
    """M(q) = H∘cos(q_i − q_j) and ∂g/∂q = diag(γ cos(q − φ_g)) at random configurations."""
    m_tol = STRUCTURE_RTOL * max(float(np.max(np.abs(h))), 1e-300)
    g_tol = STRUCTURE_RTOL * max(float(np.max(np.abs(gamma))), 1.0)
    return _identity_holds(
        m_fn, p_value, lambda q: h * np.cos(q[:, None] - q[None, :]), m_tol, samples
    ) and _identity_holds(
        dg_fn, p_value, lambda q: np.diag(gamma * np.cos(q - gravity_angle)), g_tol, samples
    )


def _identity_holds(
    fn: ca.Function,
    p_value: np.ndarray,
    want: Callable[[np.ndarray], np.ndarray],
    tol: float,
    samples: int = STRUCTURE_SAMPLES,
) -> bool:
    """fn(q) (an n×n matrix, column-major) = want(q) within ``tol`` entrywise at ``samples``
    seeded random configurations (the same ones for every call)."""
    n = fn.size1_in(0)
    rng = np.random.default_rng(0)
    qs = rng.uniform(-math.pi, math.pi, size=(n, samples))
    got = np.array(fn.map(samples)(qs, p_value), dtype=float)
    return all(
        np.max(np.abs(got[:, k].reshape(n, n, order="F") - want(qs[:, k]))) <= tol
        for k in range(samples)
    )


@dataclass(frozen=True)
class RelativeGravity:
    """γ of the module docstring for a planar arm with relative angles, as an enclosure."""

    gamma: np.ndarray
    gamma_radius: np.ndarray
    gravity_angle: float

    @property
    def n(self) -> int:
        return self.gamma.size


def relative_gravity(model: ManipulatorModel) -> RelativeGravity | None:
    """γ of a planar arm with relative angles (module docstring), or None where
    ∂g_rel/∂q = Lᵀ diag(γ cos(Lq − φ_g)) L fails at the sampled configurations.

    At q* = L⁻¹(φ_g, …, φ_g) the Jacobian X = ∂g_rel/∂q is Lᵀ Γ L, so γ_k = (L⁻ᵀ X L⁻¹)_kk
    = X_kk − X_k,k+1 − X_k+1,k + X_k+1,k+1 (X_nn for the last): sums of X's enclosure, the
    radii added and the sums' rounding too.
    """
    found = _functions(model, "relative")
    if found is None:
        return None
    _, dg_fn, p_value, angle = found
    n = model.n
    at = np.zeros(n)
    at[0] = angle  # p = Lq* = (φ_g, …, φ_g)
    lo, hi = _enclose(dg_fn, at, p_value, n)
    mid, rad = _mid_rad(lo, hi)
    diff = _difference(n)  # L⁻ᵀ: entries 0, ±1 (four terms per γ_k, each exact)
    gamma = np.diag(diff @ mid @ diff.T)
    size = np.diag(np.abs(diff) @ (np.abs(mid) + rad) @ np.abs(diff).T)
    radius = np.diag(np.abs(diff) @ rad @ np.abs(diff).T) + 8 * _EPS * size
    lower = np.tril(np.ones((n, n)))
    tol = STRUCTURE_RTOL * max(float(np.max(np.abs(gamma))), 1.0) * n * n

    def want(q: np.ndarray) -> np.ndarray:
        return lower.T @ np.diag(gamma * np.cos(lower @ q - angle)) @ lower

    if not _identity_holds(dg_fn, p_value, want, tol):
        return None
    return RelativeGravity(gamma, radius, angle)


def relative_c_g_bound(s: RelativeGravity) -> ClosedForm:
    """cg = λmax(Lᵀ diag(|γ|) L) (module docstring), reached at cos(p_k − φ_g) = sign γ_k.

    LᵀDL is increasing in D ⪰ 0, so |γ| + Δγ bounds every γ of the enclosure; LAPACK's
    eigenvalue gets :func:`.tensor_norm.rounding_margin`.
    """
    n = s.n
    lower = np.tril(np.ones((n, n)))
    top = (np.abs(s.gamma) + s.gamma_radius) * (1 + 2 * _EPS)
    a = (lower.T * top) @ lower  # Σ_k top_k, exact up to n roundings of positive terms
    a = a * (1 + 2 * n * _EPS)
    w, v = np.linalg.eigh(a)
    value = float(w[-1] + rounding_margin(a[None])[0])
    p = s.gravity_angle + np.where(s.gamma >= 0, 0.0, math.pi)
    q = np.remainder(_difference(n).T @ p + math.pi, 2 * math.pi) - math.pi  # L⁻¹p
    return ClosedForm(_up(value), q, (v[:, -1],))


def _difference(n: int) -> np.ndarray:
    """L⁻ᵀ for L lower triangular of ones: q = L⁻¹p is (Dᵀ p) with this D (1 on the
    diagonal, −1 above it), so p_k − p_k−1 per joint."""
    return np.eye(n) - np.eye(n, k=1)


def lambda_bounds(s: PlanarStructure) -> tuple[ClosedForm, ClosedForm]:
    """(λm{M}, λM{M}) = (λmin H, λmax H) with the rounding of the module docstring."""
    w, v = np.linalg.eigh(s.h)
    slack = rounding_margin(s.h[None])[0] + norm_bound(s.h_radius[None])[0]
    zero = np.zeros(s.n)
    low = ClosedForm(_down(w[0] - slack), zero, (v[:, 0],))
    high = ClosedForm(_up(w[-1] + slack), zero, (v[:, -1],))
    return low, high


def c1_bound(s: PlanarStructure) -> ClosedForm:
    """c1 = max_j (Σ_{i≠j} H_ij²)^½ (module docstring), reached at y = z = e_j."""
    off = _off_diagonal_upper(s)
    sums = np.sum(off * off, axis=0) * (1 + 2 * s.n * _EPS)
    j = int(np.argmax(sums))
    q = np.zeros(s.n)
    q[j] = 0.5 * math.pi  # q_i − q_j = −π/2 for every i ≠ j
    e = np.eye(s.n)[j]
    return ClosedForm(_up(math.sqrt(float(sums[j]))), q, (e, e))


def c2_bound(s: PlanarStructure) -> ClosedForm:
    """c2 = max_j λmax(Q_j)^½ (module docstring), reached at q = 0, y = z = e_j."""
    off = _off_diagonal_upper(s)
    best, where, top = -1.0, 0, np.zeros(s.n)
    for j in range(s.n):
        h2 = off[:, j] ** 2 * (1 + 2 * _EPS)
        q_j = np.diag(h2)
        q_j[j, :] = q_j[:, j] = -h2
        q_j[j, j] = float(np.sum(h2)) * (1 + s.n * _EPS)
        w, v = np.linalg.eigh(q_j)
        value = float(w[-1] + rounding_margin(q_j[None])[0])
        if value > best:
            best, where, top = value, j, v[:, -1]
    e = np.eye(s.n)[where]
    return ClosedForm(_up(math.sqrt(max(best, 0.0))), np.zeros(s.n), (e, e, top))


def c_g_bound(s: PlanarStructure) -> ClosedForm:
    """cg = max_i |γ_i|, reached at q_i = φ_g with u = e_i."""
    upper = np.abs(s.gamma) + s.gamma_radius
    i = int(np.argmax(upper))
    q = np.zeros(s.n)
    q[i] = math.remainder(s.gravity_angle, 2 * math.pi)
    return ClosedForm(_up(float(upper[i])), q, (np.eye(s.n)[i],))


def alpha_m_bound(
    s: PlanarStructure,
    *,
    rtol: float,
    budget: int,
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> ClosedForm:
    """αM = sup over unit z of σmax([D_z, H]) (4): a closed-form bound, then cones of z.

    A = [D_z, H] is antisymmetric, so its singular values come in pairs and
    2σmax(A)² ≤ ‖A‖_F² = 2 zᵀL z, with L the Laplacian of the weights H_ij² (i ≠ j):
    αM ≤ λmax(L)^½ (:func:`alpha_m_frobenius`). That is exact when A is of rank two at
    the maximiser, nearly so for the arms measured (within 4e-6 relative from 3 to 10
    links). The witness z is :func:`_polish_z` from L's top eigenvector. Where the bound is
    not within rtol of the witness's value, the branch and bound over cones of z
    (:class:`SphereCaps`) takes over and the least of the two is certified.

    The cones: A depends on the differences of z only, so z = B w with B the Helmert basis
    of 1⊥ (orthonormal columns, ⊥ (1, …, 1)) and w on the unit sphere of R^(n−1). B is
    rounded: every unit z is B̃w + c·1 with |w| ≤ 1/(1 − ‖B̃ − B‖₂) and ‖B̃ − B‖₂ ≤ 2ε√(n − 1),
    so the search's bound is multiplied by 1 + 4nε. The witness: the eigenvector
    A v = iσ v of A at the best z, x = |v| and q = arg v (module docstring).
    """
    n = s.n
    frobenius, z0 = alpha_m_frobenius(s)
    z_best = _polish_z(s.h, z0)
    reached = _sigma_lower(s.h, z_best)
    certified, boxes, converged = frobenius, 0, True
    if frobenius - reached > rtol * abs(reached) + ATOL:
        caps = SphereCaps(s.h, helmert_basis(n))
        res = search(caps, caps, rtol=rtol, budget=budget, deadline=deadline, progress=progress)
        slack = 2 * norm_bound(s.h_radius[None])[0]
        certified = min(frobenius, _up(res.upper * (1 + 4 * n * _EPS) + slack))
        boxes, converged = res.boxes, res.converged
        z_cone = _polish_z(s.h, caps.direction(res.argmax))
        if _sigma_lower(s.h, z_cone) > reached:
            z_best, reached = z_cone, _sigma_lower(s.h, z_cone)
        converged = converged or certified - reached <= rtol * abs(reached) + ATOL
    a_best = (z_best[:, None] - z_best[None, :]) * s.h
    _, vecs = np.linalg.eigh(-1j * a_best)
    v = vecs[:, -1]
    x = np.abs(v) / np.linalg.norm(np.abs(v))
    return ClosedForm(
        certified,
        np.angle(v),
        (x,),
        boxes=boxes,
        converged=converged,
        method="closed form, z-search",
    )


def alpha_m_frobenius(s: PlanarStructure) -> tuple[float, np.ndarray]:
    """λmax(L)^½ ≥ αM (:func:`alpha_m_bound`) and L's top eigenvector.

    L = Σ_{i<j} W_ij (e_i − e_j)(e_i − e_j)ᵀ grows with each weight, so W = (|H| + ΔH)²
    (rounded up) covers H's enclosure; LAPACK's eigenvalue gets the margin of
    :func:`.matrix_bounds.rounding_margin`.
    """
    off = _off_diagonal_upper(s)
    weights = off * off * (1 + 2 * _EPS)
    lap = np.diag(np.sum(weights, axis=1) * (1 + s.n * _EPS)) - weights
    w, v = np.linalg.eigh(lap)
    top = float(w[-1] + rounding_margin(lap[None])[0])
    return _up(math.sqrt(max(top, 0.0))), v[:, -1]


def _sigma_lower(h: np.ndarray, z: np.ndarray) -> float:
    """σmax([D_z, H]) in floats: the witness's value (the caller's attained value is the
    model's own expression in interval arithmetic; this one only steers)."""
    return float(np.linalg.norm((z[:, None] - z[None, :]) * h, 2))


class SphereCaps:
    """sup over unit w of φ(w) = σmax(A(B w)), A(z)_ij = (z_i − z_j) H_ij, on boxes of cones.

    φ is convex and 1-homogeneous. The unit sphere of R^m is the radial image of the faces
    w_f = ±1 of the cube [−1, 1]^m; as φ(−w) = φ(w), the m faces w_f = +1 suffice. A box
    is (f, a box of the face's other m − 1 coordinates); its cone meets the plane tangent to
    the sphere at the box centre's direction c in the convex hull of the box vertices
    projected centrally onto it, v' = v / (c·v). A unit w of the cone is p/|p| with p on that
    plane, |p| ≥ 1, so φ(w) = φ(p)/|p| ≤ φ(p) ≤ max over the vertices of φ(v') (convexity):
    the bound. No Taylor remainder: its overestimate is second order at the maximiser (where
    ∇φ ∥ c, and the vertices move orthogonally to c). Rounding: A's entries (z from v'
    in floats) and the projected vertices' positions, by the Lipschitz constant
    2‖|H|‖₂ of z ↦ A(z); LAPACK by the margin of :func:`.matrix_bounds.functional_upper`.
    The box's bound is also the largest ‖A‖_F/√2 at the projected vertices (convex, ≥ φ:
    see :func:`alpha_m_bound`; its rounding by the Frobenius norm of the entries' and the
    Lipschitz constant 2‖|H|‖₂/√2 ≥ λmax(L)^½), the least of the two taken.
    Coordinate 0 of a box is its face (never split); the search
    (:func:`.branch_bound.search`) starts from the m faces.
    """

    name = "alpha_M"

    def __init__(self, h: np.ndarray, basis: np.ndarray) -> None:
        self.h, self.basis = h, basis
        self.n, self.m = basis.shape
        m = self.m
        faces = np.arange(m, dtype=float)[None, :]
        self.lower = np.vstack([faces, -np.ones((m - 1, m))])
        self.upper = np.vstack([faces, np.ones((m - 1, m))])
        self.active = np.array([False] + [True] * (m - 1))
        self.signs = np.array(list(itertools.product((-1.0, 1.0), repeat=m - 1)))
        self.others = np.array([[k for k in range(m) if k != f] for f in range(m)], dtype=int)
        self.lipschitz = 2 * float(np.linalg.norm(np.abs(h), 2)) * (1 + 1e-12)

    def _embed(self, face: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Points (B, K, m) of the faces ``face`` (B,) from their other coordinates u."""
        b, k, _ = u.shape
        w = np.empty((b, k, self.m))
        rows, cols = np.arange(b)[:, None, None], np.arange(k)[None, :, None]
        w[rows, cols, self.others[face][:, None, :]] = u
        w[np.arange(b)[:, None], np.arange(k)[None, :], face[:, None]] = 1.0
        return w

    def _matrices(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A(B w) of points w (K, m) in floats, and bounds of the spectral and the Frobenius
        norm of their rounding."""
        z = w @ self.basis.T
        a = (z[:, :, None] - z[:, None, :]) * self.h
        # |fl(z) − z| ≤ 2mε|w||B| per entry, then the difference and the product: ≤ 8mε
        e = 8 * self.m * _EPS * (np.abs(z)[:, :, None] + np.abs(z)[:, None, :]) * np.abs(self.h)
        e = e + 8 * self.m * _EPS * np.linalg.norm(w, axis=1)[:, None, None] * np.abs(self.h)
        return a, norm_bound(e), np.sqrt(np.sum(e * e, axis=(1, 2))) * (1 + 1e-12)

    def direction(self, x: np.ndarray) -> np.ndarray:
        """The unit z of the centre x (face, other coordinates) of a box."""
        w = self._embed(np.array([int(round(x[0]))]), np.asarray(x[1:])[None, None, :])[0, 0]
        return self.basis @ (w / np.linalg.norm(w))

    def __call__(
        self, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        face = np.rint(lo[0]).astype(int)
        b, nv = lo.shape[1], self.signs.shape[0]
        centre_u = 0.5 * (lo[1:] + hi[1:])
        radius = np.maximum(hi[1:] - centre_u, centre_u - lo[1:])
        wc = self._embed(face, centre_u.T[:, None, :])[:, 0, :]
        c = wc / np.linalg.norm(wc, axis=1, keepdims=True)
        verts = centre_u.T[:, None, :] + self.signs[None] * radius.T[:, None, :]
        wv = self._embed(face, verts)
        dots = np.einsum("bvm,bm->bv", wv, c)
        proj = wv / np.where(dots > 0, dots, np.nan)[:, :, None]
        flat = np.nan_to_num(proj.reshape(b * nv, self.m))
        at_v, entry_err, entry_fro = self._matrices(flat)
        moved = self.lipschitz * 4 * self.m * _EPS * np.linalg.norm(flat, axis=1)
        values = functional_upper("norm", at_v) + entry_err + moved
        # ‖A‖_F/√2 ≥ σmax(A) (antisymmetric: paired singular values) is convex too
        fro = np.sqrt(0.5 * np.sum(at_v * at_v, axis=(1, 2)) * (1 + 2 * self.n**2 * _EPS))
        fro = fro + (entry_fro + moved) / math.sqrt(2.0) * (1 + 2 * _EPS)
        upper = np.minimum(values.reshape(b, nv).max(axis=1), fro.reshape(b, nv).max(axis=1))
        upper = upper * (1 + 2 * _EPS)
        upper = np.where(np.all(dots > 0, axis=1), upper, np.inf)
        at_c, err_c, _ = self._matrices(c)
        target = lower_value(at_c, "norm")
        # c is unit only to rounding (φ is 1-homogeneous): a relative 4mε more off
        proven = target * (1 - 4 * self.m * _EPS) - 2 * rounding_margin(at_c) - err_c
        split = 1 + np.argmax(radius, axis=0) if self.m > 1 else np.zeros(b, dtype=int)
        return upper, proven, target, split


def helmert_basis(n: int) -> np.ndarray:
    """Orthonormal columns spanning the complement of (1, …, 1) in R^n (n × (n − 1))."""
    basis = np.zeros((n, n - 1))
    for k in range(1, n):
        basis[:k, k - 1] = 1.0
        basis[k, k - 1] = -float(k)
        basis[:, k - 1] /= math.sqrt(k * (k + 1))
    return basis


def _polish_z(h: np.ndarray, z: np.ndarray, sweeps: int = 50) -> np.ndarray:
    """Ascent of the convex, 1-homogeneous σmax([D_z, H]) on the sphere: z ← ∇σ/‖∇σ‖.

    Each step does not decrease σ (convexity: σ(z') ≥ σ(z) + ∇σ·(z' − z) and ∇σ·z = σ),
    so the witness ends at a local max at least as good as the search's best box centre.
    """
    for _ in range(sweeps):
        a = (z[:, None] - z[None, :]) * h
        u, _, vh = np.linalg.svd(a)
        left, right = u[:, 0], vh[0]
        # ∂σ/∂z_k = uᵀ (E_k H − H E_k) v = u_k (H v)_k − (H u)_k v_k
        grad = left * (h @ right) - (h @ left) * right
        norm = float(np.linalg.norm(grad))
        if norm == 0.0:
            break
        z = grad / norm
    return z


def _off_diagonal_upper(s: PlanarStructure) -> np.ndarray:
    """|H_ij| + ΔH_ij off the diagonal, 0 on it (c1, c2 are increasing in each |H_ij|)."""
    off = np.abs(s.h) + s.h_radius
    np.fill_diagonal(off, 0.0)
    return off


def _enclose(
    f: ca.Function, q: np.ndarray, p_value: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    ((lo, hi),) = iv.IntervalFunction(f)(iv.point(q[:, None]), iv.point(p_value))
    return lo[:, 0].reshape(n, n, order="F"), hi[:, 0].reshape(n, n, order="F")


def _mid_rad(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mid = 0.5 * (lo + hi)
    return mid, np.nextafter(np.maximum(hi - mid, mid - lo), np.inf)


def _up(x: float) -> float:
    return float(np.nextafter(x * (1 + 2 * _EPS) if x > 0 else x, np.inf))


def _down(x: float) -> float:
    return float(np.nextafter(x * (1 - 2 * _EPS) if x > 0 else x * (1 + 2 * _EPS), -np.inf))
