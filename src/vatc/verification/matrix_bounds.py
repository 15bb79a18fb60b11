"""Certified sup of a matrix or tensor norm over boxes of the configuration space only.

The constants of P2–P4 are norms, over unit vectors, of arrays that depend on q alone:

========  ======================================  ========================  ==========
constant  array T(q)                               functional                 paper
========  ======================================  ========================  ==========
λM{M}     M(q)                                     λmax                       (3)
λm{M}     −M(q)                                    λmax (= −λmin M)           (3)
αM        ∂_k M_ij (3-tensor)                      spectral norm              (4)
c1        C(q, e_k)_ij (3-tensor)                  spectral norm              (5)
c2        ∂_l C(q, e_k)_ij (4-tensor)              spectral norm              (7)
cg        ∂_k g_i (matrix)                         spectral norm              (8)
========  ======================================  ========================  ==========

(the spectral norm of a tensor is the sup of the multilinear form over unit vectors, e.g.
c1 = sup ‖C(q, y) z‖ over unit y, z). So the box has the dimension of q only (minus the
coordinates a symmetry removes), whatever the number of unit vectors: the search no longer
grows by n − 1 dimensions per unit vector.

Bound on a box Q = c ± r. Each entry of T is expanded about the centre,
T(c + δ) = T(c) + Σ_k δ_k ∂_k T(c) + R(δ), with |R_ij(δ)| ≤ E_ij = Σ_k r_k·dev_ijk, where
dev_ijk bounds |∂_k T_ij(ξ) − ∂_k T_ij(c)| over the box (interval enclosure of ∂_k T on Q,
:mod:`.intervals`), so E is O(|r|²); for matrices E is also bounded by the Lagrange form
½ Σ_kl r_k r_l max|∂_kl T_ij(Q)| (interval second derivatives), the smaller taken entrywise.
For a matrix functional φ that is convex and 1-Lipschitz in the spectral norm (λmax of a
symmetric matrix; the spectral norm):

    sup_Q φ(T) ≤ max over the 2^d vertices δ ∈ {±r} of φ(T(c) + Σ δ_k ∂_k T(c)) + ‖E‖₂,

because an affine function of δ composed with a convex φ attains its max on a vertex, and
‖R‖₂ ≤ ‖E‖₂ ≤ min(‖E‖_F, √(‖E‖₁‖E‖∞)) (Weyl: λ(A + R) ≤ λ(A) + ‖R‖₂). The bound is exact
in the limit of small boxes, its overestimate O(|r|²). For d > :data:`VERTEX_DIMS` the
vertices are replaced by the centre and the first-order terms join E (overestimate O(|r|)).

Tensors: the spectral norm of a tensor is bounded by the spectral norm of each of its
flattenings (a grouping of the indices into rows and columns: ‖T(u, v, …)‖ ≤ ‖T_(rows;cols)‖
because u ⊗ v ⊗ … is a unit vector); the bound is the least over the flattenings. It is
exact for matrices, and for the tensors of planar arms with absolute angles most of the time
(c1 and c2 exactly; αM within a few per cent, docs/verification.md); the report prints the
pointwise looseness as the method gap. ``maximize_matrix(..., cones=True)`` closes it: q and
cones of the unit vectors are searched together (:class:`_ConeEnclosure`,
:mod:`.tensor_norm`), at many more boxes.

Rounding: entries and derivatives at the centre are interval enclosures (their radius joins
E); forming the vertex matrices adds at most (d + 2) ulp per entry (added to E); the
eigenvalue/singular value routines of LAPACK are backward stable, their error is covered by
a margin of 64·max(rows, cols)·ε·‖A‖_F per evaluated matrix.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from vatc.verification import intervals as iv
from vatc.verification.branch_bound import search
from vatc.verification.tensor_norm import (
    chosen_flattening_bound,
    cone_bound,
    flatten,
    flattening_bound,
    functional_upper,
    least_flattening,
    norm_bound,
    remainder_norm,
    rounding_margin,
)

VERTEX_DIMS = 6  # up to 2^6 vertices per box
EDGE = 1e-9  # boxes reach a little past ±π so rounding of π cannot leave a gap
_EPS = np.finfo(float).eps


@dataclass
class MatrixObjective:
    """sup over a box of x of φ(T(x)) with T a tensor (``shape``) of CasADi entries.

    ``flattenings``: the row-index groups (each a tuple of axes; the other axes make the
    columns); ``functional``: "lmax" (T a symmetric matrix) or "norm".
    """

    name: str
    x: ca.SX
    entries: ca.SX  # T's entries in C order, a column
    shape: tuple[int, ...]
    functional: str
    flattenings: tuple[tuple[int, ...], ...]
    p: ca.SX
    p_value: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        self.active = np.array(
            [ca.depends_on(self.entries, self.x[i]) for i in range(self.x.numel())], dtype=bool
        ) & (np.asarray(self.upper) > np.asarray(self.lower))
        xa = ca.vertcat(*[self.x[i] for i in np.nonzero(self.active)[0]])
        jac = ca.jacobian(self.entries, xa) if self.active.any() else ca.SX(0, 1)
        self.value_fn = ca.Function(f"{self.name}_T", [self.x, self.p], [self.entries])
        outputs = [self.entries, jac]
        # matrices: the second derivatives too (the Lagrange remainder, half the Lipschitz one)
        self.second_order = len(self.shape) == 2 and bool(self.active.any())
        if self.second_order:
            outputs.append(ca.jacobian(ca.vec(jac), xa))
        self._tj = iv.IntervalFunction(ca.Function(f"{self.name}_TJ", [self.x, self.p], outputs))


def _top_vectors(functional: str, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit u, v with uᵀ A v = φ(A) for each matrix of the batch (top eigen/singular pair)."""
    if functional == "lmax":
        v = np.linalg.eigh(0.5 * (a + np.swapaxes(a, 1, 2)))[1][:, :, -1]
        return v, v
    u = np.linalg.eigh(a @ np.swapaxes(a, 1, 2))[1][:, :, -1]
    v = (np.swapaxes(a, 1, 2) @ u[:, :, None])[:, :, 0]
    return u, v / np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]


def reached_at(centre: np.ndarray, radius: np.ndarray, functional: str) -> np.ndarray:
    """A value φ takes at each centre (B, *shape), rounded down: the LAPACK / power-iteration
    rounding (twice the margin) and the centre's own enclosure radius (B, *shape; Weyl)."""
    b, rows = centre.shape[0], centre.shape[1]
    as_matrix = centre.reshape(b, rows, -1)
    reached = lower_value(centre, functional) - 2 * rounding_margin(as_matrix)
    return reached - norm_bound(radius.reshape(b, rows, -1))


def lower_value(t: np.ndarray, functional: str, sweeps: int = 6) -> np.ndarray:
    """A value the tensor norm reaches (≤ the norm): alternating maximisation over unit vectors.

    For a matrix this is its top singular value / eigenvalue; for tensors a few sweeps of
    higher-order power iteration from :func:`_start_vectors`. Plain floating point: the
    caller subtracts the rounding margin.
    """
    if t.ndim == 3:
        if functional == "lmax":
            return np.linalg.eigvalsh(0.5 * (t + np.swapaxes(t, 1, 2)))[:, -1]
        return np.linalg.svd(t, compute_uv=False)[:, 0]
    vs = _start_vectors(t)
    value = np.zeros(t.shape[0])
    for _ in range(sweeps):
        for a in range(t.ndim - 1):
            x = _contract_except(t, vs, a)
            value = np.linalg.norm(x, axis=1)
            vs[a] = x / np.maximum(value, 1e-300)[:, None]
    return value


def _start_vectors(t: np.ndarray) -> list[np.ndarray]:
    """Unit vectors axis by axis: the top left singular vector of what is left, contracted.

    Never all zero for a non-zero tensor (each step keeps the top singular value).
    """
    b, order = t.shape[0], t.ndim - 1
    vs = []
    rest = t
    for _ in range(order - 1):
        flat = rest.reshape(b, rest.shape[1], -1)
        u = np.linalg.svd(flat, full_matrices=False)[0][:, :, 0]
        vs.append(u)
        rest = np.einsum("bi,bi...->b...", u, rest)
    norm = np.linalg.norm(rest, axis=1)
    vs.append(rest / np.maximum(norm, 1e-300)[:, None])
    return vs


def _contract_except(t: np.ndarray, vs: list[np.ndarray], keep: int) -> np.ndarray:
    x = t
    for k in reversed(range(t.ndim - 1)):
        if k == keep:
            continue
        x = np.moveaxis(x, 1 + k, -1)
        x = np.einsum("b...i,bi->b...", x, vs[k])
    return x.reshape(t.shape[0], -1)


@dataclass
class MatrixBoundResult:
    """Certified sup, the method's pointwise value and a reached value, and the cost."""

    upper: float
    pointwise: float  # max over the box centres of the closed-form bound at the point
    attained: float  # max over the box centres of a value the functional reaches
    argmax: np.ndarray
    boxes: int
    converged: bool


@dataclass
class _Expansion:
    """T on a batch of B boxes: the affine part's vertex arrays (B, V, *shape), the centre
    array (B, *shape), the entrywise remainder (B, *shape), the centre's enclosure radius
    (B, *shape); for the split: ∂T at the centre and its deviation over the box (d, m, B),
    the box radii (d, B)."""

    vertices: np.ndarray
    centre: np.ndarray
    remainder: np.ndarray
    centre_radius: np.ndarray
    j_mid: np.ndarray
    dev: np.ndarray
    r: np.ndarray


class _Enclosure:
    """The bound on a batch of boxes (module docstring)."""

    def __init__(self, obj: MatrixObjective) -> None:
        self.obj = obj
        self.act = np.nonzero(obj.active)[0]
        self.d = self.act.size
        self.p = iv.point(obj.p_value)
        self.signs: np.ndarray | None = None
        if self.d <= VERTEX_DIMS:
            signs = np.array(list(itertools.product((-1.0, 1.0), repeat=self.d)))
            self.signs = signs.reshape(-1, self.d) if self.d else np.zeros((1, 0))

    def __call__(
        self, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        obj, shape = self.obj, self.obj.shape
        b = lo.shape[1]
        ex = self.expand(lo, hi)
        vertices, centre, e_t, t_rad = ex.vertices, ex.centre, ex.remainder, ex.centre_radius
        nv = vertices.shape[1]
        # the closed form at the centre for every flattening; the vertex bound for the
        # flattening that is least there (any flattening gives a valid bound)
        pointwise, choice = least_flattening(obj.functional, centre, obj.flattenings)
        if len(shape) != 2:
            upper = chosen_flattening_bound(obj.functional, vertices, e_t, choice, obj.flattenings)
        else:  # a matrix (one flattening): the eigenbasis bound at each vertex (convex in δ)
            fv = vertices.reshape(b * nv, *shape)
            ev = np.repeat(e_t, nv, axis=0)
            if obj.functional == "norm":
                fv, ev = _dilate(fv), _dilate(ev)
            else:
                fv = 0.5 * (fv + np.swapaxes(fv, 1, 2))
            upper = (
                eigenbasis_bound(fv, ev, weyl=obj.functional == "lmax").reshape(b, nv).max(axis=1)
            )
            if obj.functional == "norm":  # Weyl (for λmax: inside eigenbasis_bound)
                weyl = functional_upper(obj.functional, fv[:, : shape[0], shape[0] :])
                upper = np.minimum(upper, weyl.reshape(b, nv).max(axis=1) + norm_bound(e_t))
            upper = np.where(np.isnan(upper), np.inf, upper)
        reached = reached_at(centre, t_rad, obj.functional)
        split = self._split(centre, ex.j_mid, ex.dev, ex.r, b)
        return upper, pointwise, reached, split

    def expand(self, lo: np.ndarray, hi: np.ndarray) -> _Expansion:
        """The first-order expansion of T on each box (module docstring)."""
        d, shape = self.d, self.obj.shape
        b = lo.shape[1]
        c = 0.5 * (lo + hi)
        r = np.maximum(hi - c, c - lo)[self.act]  # (d, B), rounded: c is not exactly central
        # the centres (point intervals) and the boxes in one pass of the interpreter
        out = self.obj._tj(
            (np.concatenate([c, lo], axis=1), np.concatenate([c, hi], axis=1)), self.p
        )
        (t_lo, t_hi), (j_lo, j_hi) = out[0], out[1]
        jb_lo, jb_hi = j_lo[:, b:], j_hi[:, b:]
        t_lo, t_hi, j_lo, j_hi = t_lo[:, :b], t_hi[:, :b], j_lo[:, :b], j_hi[:, :b]
        t_mid = 0.5 * (t_lo + t_hi)  # (m, B)
        t_rad = 0.5 * (t_hi - t_lo)
        m = t_mid.shape[0]
        j_mid = self._jac(j_lo, j_hi, m, b, mid=True)
        j_rad = self._jac(j_lo, j_hi, m, b, mid=False)
        dev = np.maximum(
            np.abs(self._jac(jb_hi, jb_hi, m, b, mid=True) - j_mid),
            np.abs(self._jac(jb_lo, jb_lo, m, b, mid=True) - j_mid),
        )
        dev = np.where(np.isnan(dev), np.inf, dev) + j_rad
        e = t_rad + np.einsum("kb,kmb->mb", r, dev)  # remainder bound per entry
        if self.obj.second_order:
            # Taylor with the Lagrange remainder: |R_ij| ≤ ½ Σ_kl r_k r_l max|∂_kl T_ij(Q)|,
            # plus the centre's enclosure radii; rounded up (products of non-negatives)
            h_lo, h_hi = out[2][0][:, b:], out[2][1][:, b:]
            h = np.maximum(np.abs(h_lo), np.abs(h_hi)).reshape(d, d, m, b)
            h = np.where(np.isnan(h), np.inf, h)
            second = 0.5 * np.einsum("lb,kb,lkmb->mb", r, r, h)
            e2 = (t_rad + np.einsum("kb,kmb->mb", r, j_rad) + second) * (1 + 4 * (d + 2) * _EPS)
            e = np.minimum(e, e2)
        first = np.abs(j_mid) * r[:, None, :]  # (d, m, B): |δ_k ∂_k T|
        scale = np.abs(t_mid) + np.sum(first, axis=0)
        e_round = (d + 2) * _EPS * scale
        e = e + e_round
        if self.signs is None:  # centre only; first-order terms join the remainder
            e = e + np.sum(first, axis=0)
            vertices = t_mid.T[:, None, :]  # (B, 1, m)
        else:
            steps = self.signs[None, :, :] @ (r.T[:, :, None] * np.moveaxis(j_mid, 2, 0))
            vertices = t_mid.T[:, None, :] + steps  # (B, V, m)
        return _Expansion(
            vertices.reshape(b, vertices.shape[1], *shape),
            t_mid.T.reshape(b, *shape),
            e.T.reshape(b, *shape),
            t_rad.T.reshape(b, *shape),
            j_mid,
            dev,
            r,
        )

    def _split(
        self, centre: np.ndarray, j_mid: np.ndarray, dev: np.ndarray, r: np.ndarray, b: int
    ) -> np.ndarray:
        """Split along the coordinate with the largest r_k·(|∂_k φ| + ‖dev_k‖₂).

        ∂_k φ = uᵀ ∂_k A v from the top singular (eigen) vectors u, v of the first flattening
        at the centre: the spread of the vertex values along k; dev_k drives the remainder.
        λmax of a symmetric matrix: the widest coordinate, measured the better (λm{M} of the
        4-link arm: 10 % fewer boxes; cg of that arm, a norm, needs ten times more with it).
        """
        if not self.d:
            return np.zeros(b, dtype=int)
        if self.obj.functional == "lmax":
            return self.act[np.argmax(r, axis=0)]
        rows = self.obj.flattenings[0]
        u0, v0 = _top_vectors(self.obj.functional, flatten(centre, rows))
        shape = self.obj.shape
        jk = flatten(np.moveaxis(j_mid, 2, 1).reshape(self.d * b, *shape), rows)
        jk = jk.reshape(self.d, b, *jk.shape[1:])
        grad = np.abs(((u0[None, :, None, :] @ jk) @ v0[None, :, :, None])[:, :, 0, 0])
        dk = flatten(np.moveaxis(dev, 2, 1).reshape(self.d * b, *shape), rows)
        dk = dk.reshape(self.d, b, *dk.shape[1:])
        # the remainder as the top vectors see it (what moves the eigenbasis bound)
        left = np.linalg.norm((np.abs(u0)[None, :, None, :] @ dk)[:, :, 0, :], axis=2)
        right = np.linalg.norm((dk @ np.abs(v0)[None, :, :, None])[:, :, :, 0], axis=2)
        full = norm_bound(dk.reshape(self.d * b, *dk.shape[2:])).reshape(self.d, b)
        rem = 0.5 * (left + right) + 0.25 * full
        weight = r * (grad + np.where(np.isfinite(rem), rem, np.inf))
        return self.act[np.argmax(weight, axis=0)]

    def _jac(self, lo: np.ndarray, hi: np.ndarray, m: int, b: int, *, mid: bool) -> np.ndarray:
        """Jacobian (m·d column-major rows, B) as (d, m, B): midpoint or radius."""
        x = 0.5 * (lo + hi) if mid else 0.5 * (hi - lo)
        return x.reshape(self.d, m, b) if self.d else np.zeros((0, m, b))


class _ConeEnclosure:
    """A tensor's norm on boxes of (q, cones of the unit vectors of its first K = order − 2
    axes): :func:`.tensor_norm.cone_bound` on the expansion of :class:`_Enclosure`.

    A box's coordinates: q's, then per coned axis its cube face (fixed) and the n − 1 others
    of the face; the search starts from every combination of faces. With the K vectors in
    cones what is left is a matrix, whose σmax is exact, so the bound converges to the
    tensor norm itself, not to a flattening's.
    """

    def __init__(self, obj: MatrixObjective, q: _Enclosure) -> None:
        self.obj, self.q, self.name = obj, q, obj.name
        n, k, nq = obj.shape[0], len(obj.shape) - 2, len(obj.lower)
        self.n, self.k, self.nq = n, k, nq
        faces = np.array(list(itertools.product(range(n), repeat=k)), dtype=float).T
        nf = faces.shape[1]
        q_lo = np.repeat(np.asarray(obj.lower, dtype=float)[:, None], nf, axis=1)
        q_hi = np.repeat(np.asarray(obj.upper, dtype=float)[:, None], nf, axis=1)
        ones = np.ones((n - 1, nf))
        self.lower = np.vstack([q_lo, *[np.vstack([faces[a : a + 1], -ones]) for a in range(k)]])
        self.upper = np.vstack([q_hi, *[np.vstack([faces[a : a + 1], ones]) for a in range(k)]])
        axis_active = [False] + [True] * (n - 1)
        self.active = np.concatenate([obj.active, np.array(axis_active * k, dtype=bool)])

    def __call__(
        self, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n, k, nq, shape = self.n, self.k, self.nq, self.obj.shape
        b = lo.shape[1]
        ex = self.q.expand(lo[:nq], hi[:nq])
        c_lo, c_hi = lo[nq:].reshape(k, n, b), hi[nq:].reshape(k, n, b)
        face = np.rint(c_lo[:, 0, :]).astype(int).T
        err = norm_bound(ex.centre_radius.reshape(b, shape[0], -1))
        ub, found = cone_bound(
            ex.vertices,
            remainder_norm(ex.remainder),
            face,
            np.transpose(c_lo[:, 1:, :], (2, 0, 1)),
            np.transpose(c_hi[:, 1:, :], (2, 0, 1)),
            centre=ex.centre,
            centre_error=err,
        )
        ub = np.where(np.isnan(ub), np.inf, ub)
        # the q-box's own flattening bound holds for every cone of it (and prunes big boxes)
        flat = flattening_bound(ex.vertices, ex.remainder)
        flat_centre = flattening_bound(ex.centre[:, None], np.zeros_like(ex.remainder))
        as_matrix = ex.centre.reshape(b, shape[0], -1)
        hopm = lower_value(ex.centre, self.obj.functional)
        reached = np.maximum(hopm - 2 * rounding_margin(as_matrix) - err, found)
        target = np.maximum(hopm, found)
        # split a cone where the cones bind (the widest of theirs and q's, both angle-like)
        # or where the flattening's excess at the centre outweighs the q-box's spread
        cone_w = (c_hi[:, 1:, :] - c_lo[:, 1:, :]).reshape(k * (n - 1), b)
        q_split = self.q._split(ex.centre, ex.j_mid, ex.dev, ex.r, b)
        q_w = (hi[:nq] - lo[:nq])[q_split, np.arange(b)]
        widest = np.argmax(cone_w, axis=0)
        cone_dim = nq + n * (widest // (n - 1)) + 1 + widest % (n - 1)
        spread_small = flat - flat_centre < flat_centre - target
        use_cone = np.where(ub < flat, cone_w[widest, np.arange(b)] >= q_w, spread_small)
        split = np.where(use_cone, cone_dim, q_split)
        return np.minimum(ub, flat), reached, target, split


def eigenbasis_bound(a: np.ndarray, e: np.ndarray, *, weyl: bool = False) -> np.ndarray:
    """An upper bound of λmax(A + R) over every symmetric R with |R| ≤ e (entrywise).

    With A = V Λ Vᵀ and B = Vᵀ(A + R)V = [[β, cᵀ], [c, D]] split at the top eigenvalue λ_t,
    F = |V|ᵀ e |V| bounds |VᵀRV| entrywise, so β ≤ b = λ_t + F_tt, ‖c‖ ≤ ‖F_t,rest‖,
    D ≤ d·I with d = λ_second + ‖F_rest‖₂ (Weyl); xᵀBx ≤ [|x_t|, ‖y‖] [[b, ‖c‖], [‖c‖, d]]
    [|x_t|, ‖y‖]ᵀ gives λmax ≤ ½(b + d) + √(¼(b − d)² + ‖c‖²). Only the top eigenvector's
    share of R enters at first order, so this is much tighter than Weyl's λ_t + ‖e‖₂ when
    R lives where v_t is small (λm{M} of long arms: its eigenvector sits on the light distal
    links, and the large entries of the remainder are proximal). A second, never looser
    bound: xᵀBx ≤ |x|ᵀ(Λ + F)|x| (Λ is diagonal), so λmax ≤ λmax(Λ + F) (a non-negative
    off-diagonal matrix, evaluated by LAPACK with the margin of :func:`rounding_margin`); it keeps
    the structure of the whole remainder where the split lumps the rest into ‖F_rest‖₂
    (which the large proximal entries dominate). The least of the two is returned. V is
    orthogonal to rounding: δ = ‖VᵀV − I‖_F, and (2δ + δ² + 64 n ε)·(‖A‖_F + ‖F‖_F) is added;
    F is rounded up by (1 + 4nε) (two products of non-negative matrices). ``weyl``: also
    Weyl's λ_t + ‖e‖₂ (with the margin of :func:`rounding_margin`), from the same eigenvalues.
    """
    n = a.shape[-1]
    w, v = np.linalg.eigh(a)
    av = np.abs(v)
    f = (np.swapaxes(av, 1, 2) @ e @ av) * (1 + 4 * n * _EPS)
    top = n - 1
    beta = w[:, top] + f[:, top, top]
    c = np.sqrt(np.sum(f[:, top, :top] ** 2, axis=1))
    d = w[:, top - 1] + norm_bound(f[:, :top, :top]) if n > 1 else beta
    bound = 0.5 * (beta + d) + np.sqrt(0.25 * (beta - d) ** 2 + c * c)
    lf = f + w[:, :, None] * np.eye(n)
    finite = np.all(np.isfinite(lf), axis=(1, 2))
    lf = np.where(finite[:, None, None], lf, 0.0)
    whole = np.where(finite, np.linalg.eigvalsh(lf)[:, -1] + rounding_margin(lf), np.inf)
    bound = np.minimum(bound, whole)
    if weyl:
        bound = np.minimum(bound, w[:, top] + rounding_margin(a) + norm_bound(e))
    delta = np.sqrt(np.sum((np.swapaxes(v, 1, 2) @ v - np.eye(n)) ** 2, axis=(1, 2)))
    size = np.sqrt(np.sum(a * a, axis=(1, 2))) + np.sqrt(np.sum(f * f, axis=(1, 2)))
    return (bound + (2 * delta + delta * delta + 64 * n * _EPS) * size) * (1 + 4 * _EPS)


def _dilate(a: np.ndarray) -> np.ndarray:
    """[[0, A], [Aᵀ, 0]] over the last two axes."""
    rows, cols = a.shape[-2], a.shape[-1]
    out = np.zeros(a.shape[:-2] + (rows + cols, rows + cols))
    out[..., :rows, rows:] = a
    out[..., rows:, :rows] = np.swapaxes(a, -1, -2)
    return out


def maximize_matrix(
    obj: MatrixObjective, *, rtol: float, batch: int = 512, cones: bool = False, **options: Any
) -> MatrixBoundResult:
    """Branch and bound on boxes of x with the bound of the module docstring.

    Converged when the largest bound over the boxes alive is within rtol of the largest
    pointwise bound at a box centre (the method cannot do better than its pointwise value);
    boxes whose bound is below a value reached are dropped. ``options``: those of
    :func:`.branch_bound.search` (budget, deadline, progress); at the budget the bound
    still holds: it is returned, not converged. ``cones`` (tensors): search q and cones of
    the unit vectors together (:class:`_ConeEnclosure`), converging to the tensor norm
    instead of the least flattening (tighter, many more boxes: docs/verification.md).
    """
    enclose = _Enclosure(obj)
    box: MatrixObjective | _ConeEnclosure = obj
    if len(obj.shape) > 2 and cones:
        box = _ConeEnclosure(obj, enclose)

    def boxes(lo: np.ndarray, hi: np.ndarray) -> tuple:
        upper, pointwise, reached, split = enclose(lo, hi)
        return upper, reached, pointwise, split

    if isinstance(box, _ConeEnclosure):
        res = search(box, box, rtol=rtol, batch=batch, **options)
        res.argmax = res.argmax[: len(obj.lower)]
    else:
        res = search(boxes, obj, rtol=rtol, batch=batch, **options)
    return MatrixBoundResult(
        upper=res.upper,
        pointwise=res.target,
        attained=res.proven,
        argmax=res.argmax,
        boxes=res.boxes,
        converged=res.converged,
    )


def tensor_entries(arrays: Sequence[ca.SX]) -> ca.SX:
    """Stack matrices A_k (each r×c) into the entries of a tensor T[k, i, j] in C order."""
    return ca.vertcat(*[ca.reshape(a.T, a.numel(), 1) for a in arrays])


def unit_vectors_at(obj: MatrixObjective, x: np.ndarray, sweeps: int = 30) -> list[np.ndarray]:
    """Unit vectors (one per axis) where T(x)'s multilinear form is largest (local search)."""
    t = np.array(obj.value_fn(x, obj.p_value), dtype=float).reshape(1, *obj.shape)
    if t.ndim == 3:
        if obj.functional == "lmax":
            w, v = np.linalg.eigh(0.5 * (t[0] + t[0].T))
            return [v[:, -1], v[:, -1]]
        u, _, vt = np.linalg.svd(t[0])
        return [u[:, 0], vt[0]]
    vs = [
        np.linalg.svd(flatten(t, (a,))[0], full_matrices=False)[0][:, 0] for a in range(t.ndim - 1)
    ]
    vs = [v[None, :] for v in vs]
    for _ in range(sweeps):
        for a in range(t.ndim - 1):
            y = _contract_except(t, vs, a)
            vs[a] = y / max(float(np.linalg.norm(y)), 1e-300)
    return [v[0] for v in vs]


def unit_vector(angles: ca.SX, n: int) -> ca.SX:
    """A point of the unit sphere in R^n from n − 1 hyperspherical angles."""
    if n == 1:
        return ca.SX(1)
    parts = []
    prod = 1
    for k in range(n - 1):
        parts.append(prod * ca.cos(angles[k]))
        prod = prod * ca.sin(angles[k])
    parts.append(prod)
    return ca.vertcat(*parts)


def sphere_box(n: int) -> tuple[list[float], list[float]]:
    """The angles of half the unit sphere of R^n: every one in [0, π].

    With the last one in [0, π] instead of [0, 2π) this is half the sphere, and each point
    of the other half is the opposite of one of it.
    """
    return [0.0] * (n - 1), [math.pi + EDGE] * (n - 1)


def sphere_angles(v: np.ndarray) -> np.ndarray:
    """Hyperspherical angles (all in [0, π]) of ±v, inverse of :func:`unit_vector`."""
    v = np.asarray(v, dtype=float)
    n = v.size
    if v[-1] < 0:
        v = -v  # the last angle lives in [0, π]: the half sphere with sin ≥ 0 there
    angles = np.zeros(max(n - 1, 0))
    for k in range(n - 1):
        tail = float(np.linalg.norm(v[k:]))
        angles[k] = math.acos(max(-1.0, min(1.0, v[k] / tail))) if tail > 0 else 0.0
    return angles
