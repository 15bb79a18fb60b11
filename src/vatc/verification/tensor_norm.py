"""A certified upper bound of the spectral norm of a tensor over a box: flattenings, then cones.

The spectral norm of a tensor T of order r is the sup of its multilinear form over unit
vectors, ‖T‖_σ = sup |T(y_1, …, y_r)|. Constants (5) and (7) are such norms (c1: the 3-tensor
C(q, e_k)_ij, c2: the 4-tensor ∂_l C(q, e_k)_ij), and so is αM (4) (∂_k M_ij). A method that
bounds them over a box of q (the q-box method, :mod:`.matrix_bounds`; a trigonometric
expansion) hands this module, per box b,

- the corner arrays T_bv (B, V, *shape): arrays whose convex hull holds the affine part of
  T over the box (the vertices of its first-order expansion), and
- an entrywise remainder E_b ≥ |T(q) − affine part| (B, *shape),

and gets back U_b ≥ sup over the box of ‖T(q)‖_σ (:func:`tensor_norm_bound`). Both steps
use that ‖·‖_σ is a norm, hence convex: the affine part's norm is largest at a corner, and
‖R‖_σ ≤ ‖flattening of |R|‖₂ ≤ ‖flattening of E‖₂ for every flattening.

1. Flattenings: ‖T‖_σ ≤ ‖T_(rows; cols)‖₂ (u ⊗ v ⊗ … is a unit vector), so
   U ≤ min over the flattenings of max_v ‖flat T_v‖₂ + ‖flat E‖₂. Exact only where the
   flattened maximiser is of rank one: c1, c2 of relative-angle arms stay 6–8 % above.
2. Cones, where step 1 is above ``level``·(1 + ``rtol``) and the flattening's excess at the
   centre array outweighs the box's spread (the caller shrinks that by splitting): with the
   first K = r − 2 axes' unit vectors y_1 … y_K fixed, what is left is a matrix and its norm
   σmax is exact; the function (y_1, …, y_K) ↦ max_v σmax(T_v(y_1, …, y_K, ·, ·)) is convex
   in each y_k separately and 1-homogeneous, and even in each (y_k → −y_k). Each unit sphere
   is the radial image of the cube faces y_f = +1 (the even symmetry drops the −1 faces); a
   box of a face spans a cone, which meets the plane tangent to the sphere at the box
   centre's direction c in the hull of the box corners projected there, p = v / (c·v). A
   unit y of the cone is p/|p| with |p| ≥ 1, so by homogeneity and convexity in each y_k the
   cone's bound is the largest σmax(T_v(p_1, …, p_K)) over corners v and projected corners
   p_k, plus ‖R‖_σ. No remainder in y: the overestimate is second order at the maximiser
   (the SphereCaps bound of :mod:`.planar_closed_form`, here with the q-box corners inside
   the max). A branch and bound over these cones per box runs until its bound is within
   ``rtol`` of the larger of ``level`` and the best value found at the box's centre array,
   or of what the corners reach at the cones' centre directions (plus ‖R‖_σ) if that is
   less, or until ``cone_budget`` cones; its bound holds either way, and the box's bound is
   the least of the two steps. The result is exact in the limit of small boxes.

Rounding: σmax by :func:`functional_upper` (LAPACK with its margin); forming
T_v(p_1, …) adds at most γ = (K·n + 2)ε of Σ |p||T_v| per entry (norm-bounded); the
projected corners are computed in floats, off by at most 4nε|p| each, which moves σmax by at
most ‖T_v‖_F times that (T_v(·) is Lipschitz with the Frobenius norm of T_v).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_EPS = np.finfo(float).eps
CONE_BUDGET = 512  # cone boxes per q-box and call
CONE_BATCH = 256  # cone boxes bisected per sweep (all q-boxes of a call together)


def flatten(t: np.ndarray, rows: tuple[int, ...]) -> np.ndarray:
    """The flattening of a batch of tensors ``t`` (B, *shape): axes ``rows`` make the rows."""
    order = len(t.shape) - 1
    cols = tuple(a for a in range(order) if a not in rows)
    perm = (0, *(1 + a for a in rows), *(1 + a for a in cols))
    nr = int(np.prod([t.shape[1 + a] for a in rows]))
    return np.transpose(t, perm).reshape(t.shape[0], nr, -1)


def all_flattenings(order: int) -> tuple[tuple[int, ...], ...]:
    """Every grouping of ``order`` axes into rows and columns, up to transposition."""
    out = []
    for r in range(1, order // 2 + 1):
        for g in itertools.combinations(range(order), r):
            if r * 2 == order and 0 not in g:
                continue  # the transpose of one already listed
            out.append(g)
    return tuple(out)


def functional_upper(functional: str, a: np.ndarray) -> np.ndarray:
    """φ of each matrix of the batch a (B, r, c), rounded up by the margin of the docstring.

    The spectral norm comes from the Gram matrix of the shorter side: σ² = λmax(A Aᵀ), whose
    rounding (≤ c·ε·‖A‖_F² for the product, 64·r·ε·‖G‖_F for the eigenvalues) is added before
    the root.
    """
    if functional == "lmax":
        values = np.linalg.eigvalsh(0.5 * (a + np.swapaxes(a, 1, 2)))[:, -1]
        return values + rounding_margin(a)
    if a.shape[1] > a.shape[2]:
        a = np.swapaxes(a, 1, 2)
    gram = a @ np.swapaxes(a, 1, 2)
    fro2 = np.sum(a * a, axis=(1, 2))
    return root_of_top(gram, (a.shape[2] + 2) * _EPS * fro2)


def root_of_top(k: np.ndarray, err: np.ndarray) -> np.ndarray:
    """√(λmax) of each symmetric matrix of the batch k (B, m, m) that is within ``err`` (B,)
    in the spectral norm of the one meant, rounded up: LAPACK's margin
    (:func:`rounding_margin`) is added to λmax before the root (a Gram matrix: ``err`` the
    product's rounding; :mod:`.tensor_certificate`: that of the Gram matrix plus S)."""
    top = np.linalg.eigvalsh(k)[:, -1]
    return np.sqrt(np.maximum(top + err + rounding_margin(k), 0.0)) * (1 + 2 * _EPS)


def least_flattening(
    functional: str, t: np.ndarray, flattenings: Sequence[tuple[int, ...]]
) -> tuple[np.ndarray, np.ndarray]:
    """Per tensor of the batch t (B, *shape): the least φ over the flattenings (rounded up)
    and which flattening gives it (an index into ``flattenings``)."""
    least = np.full(t.shape[0], np.inf)
    choice = np.zeros(t.shape[0], dtype=int)
    for f, rows in enumerate(flattenings):
        value = functional_upper(functional, flatten(t, rows))
        choice = np.where(value < least, f, choice)
        least = np.minimum(least, value)
    return least, choice


def chosen_flattening_bound(
    functional: str,
    vertices: np.ndarray,
    remainder: np.ndarray,
    choice: np.ndarray,
    flattenings: Sequence[tuple[int, ...]],
) -> np.ndarray:
    """Per box (vertices (B, V, *shape), remainder (B, *shape)): max over its vertices of φ of
    the flattening ``flattenings[choice[b]]`` plus that flattening's ‖E‖₂ (any flattening
    bounds the tensor's norm; the one least at the centre is usually the tightest); NaN → ∞."""
    b, nv, shape = vertices.shape[0], vertices.shape[1], vertices.shape[2:]
    upper = np.full(b, np.inf)
    for f, rows in enumerate(flattenings):
        sel = np.nonzero(choice == f)[0]
        if not sel.size:
            continue
        fv = flatten(vertices[sel].reshape(sel.size * nv, *shape), rows)
        top = functional_upper(functional, fv).reshape(sel.size, nv).max(axis=1)
        ub = top + norm_bound(flatten(remainder[sel], rows))
        upper[sel] = np.where(np.isnan(ub), np.inf, ub)
    return upper


def rounding_margin(a: np.ndarray) -> np.ndarray:
    """The rounding margin of one LAPACK eigenvalue evaluation (module docstring)."""
    return 64.0 * max(a.shape[1:]) * _EPS * np.sqrt(np.sum(a * a, axis=(1, 2))) + 1e-300


def norm_bound(e: np.ndarray) -> np.ndarray:
    """An upper bound of ‖E‖₂ for entrywise non-negative E (B, r, c), rounded up."""
    fro = np.sqrt(np.sum(e * e, axis=(1, 2)))
    mixed = np.sqrt(np.max(np.sum(e, axis=2), axis=1) * np.max(np.sum(e, axis=1), axis=1))
    return np.minimum(fro, mixed) * (1 + 1e-12)


@dataclass
class TensorNormBound:
    """Per box: a certified upper bound, a value met at the centre array, the cones used."""

    upper: np.ndarray  # (B,) ≥ sup over the box of ‖T(q)‖_σ
    centre_value: np.ndarray  # (B,) ‖T_centre‖_σ reached (rounded down; -inf if not sought)
    cones: int  # cone boxes evaluated


def flattening_bound(vertices: np.ndarray, remainder: np.ndarray) -> np.ndarray:
    """Step 1 (module docstring): min over flattenings of max_v ‖flat T_v‖₂ + ‖flat E‖₂."""
    b, nv = vertices.shape[:2]
    shape = vertices.shape[2:]
    best = np.full(b, np.inf)
    for rows in all_flattenings(len(shape)):
        flat = flatten(vertices.reshape(b * nv, *shape), rows)
        value = functional_upper("norm", flat).reshape(b, nv).max(axis=1)
        best = np.minimum(best, value + remainder_norm(remainder, rows))
    return best


def remainder_norm(remainder: np.ndarray, rows: tuple[int, ...] | None = None) -> np.ndarray:
    """‖R‖_σ ≤ ‖flat E‖₂ for |R| ≤ E: the flattening ``rows``, or the least of all."""
    order = remainder.ndim - 1
    groups = (rows,) if rows is not None else all_flattenings(order)
    return np.min([norm_bound(flatten(remainder, g)) for g in groups], axis=0)


def tensor_norm_bound(
    vertices: np.ndarray,
    remainder: np.ndarray,
    *,
    centre: np.ndarray | None = None,
    centre_error: np.ndarray | None = None,
    level: float = 0.0,
    rtol: float = 1e-2,
    cone_budget: int = CONE_BUDGET,
) -> TensorNormBound:
    """U_b ≥ sup over box b of ‖T(q)‖_σ from corner arrays and a remainder (module docstring).

    ``vertices`` (B, V, n, …, n) and ``remainder`` (B, n, …, n) as in the module docstring
    (tensors of order ≥ 3, every axis of length n); ``centre`` (B, n, …): T at a point of
    each box, whose value steers the cones and is returned (``centre_error``: a bound of
    the spectral norm of its error, subtracted); ``level``: a value the caller knows is
    reached (cones only where the flattenings are above it by more than ``rtol``).
    """
    b = vertices.shape[0]
    upper = flattening_bound(vertices, remainder)
    found = np.full(b, -np.inf)
    above = upper > level * (1 + rtol)
    if centre is not None:
        # cones only where the flattening, not the box's spread, keeps the bound up: the
        # spread shrinks by splitting the box (the caller), the flattening's excess does not
        at_centre = flattening_bound(centre[:, None], np.zeros_like(remainder))
        above &= upper - at_centre < at_centre - level
    need = np.nonzero(above)[0]
    if not need.size:
        return TensorNormBound(upper, found, 0)
    rem = remainder_norm(remainder[need])
    c = None if centre is None else centre[need]
    err = None if centre_error is None or c is None else centre_error[need]
    cone_upper, cone_found, cones = _ConeSearch(vertices[need], rem, c, err).run(
        level, rtol, cone_budget
    )
    upper[need] = np.minimum(upper[need], cone_upper)
    found[need] = cone_found
    return TensorNormBound(upper, found, cones)


def cone_bound(
    vertices: np.ndarray,
    rem: np.ndarray,
    face: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    centre: np.ndarray | None = None,
    centre_error: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One cone per box: ≥ sup of ‖T(q)(y_1, …, y_K, ·, ·)‖₂ over the box and unit y_k of
    the cones (module docstring, step 2), and the centre array's value at their directions.

    ``face`` (B, K): each coned axis's cube face; ``lo``, ``hi`` (B, K, n − 1): the box on
    it; ``rem`` (B,): a bound of ‖R‖_σ (:func:`remainder_norm`). For a search over q and the
    cones together (the q-box method does that).
    """
    search = _ConeSearch(vertices, rem, centre, centre_error)
    ub, found, _ = search._bound(np.arange(vertices.shape[0]), face, lo, hi, corners=False)
    return ub, found


class _ConeSearch:
    """Step 2 of the module docstring for a batch of boxes ("owners")."""

    def __init__(
        self,
        vertices: np.ndarray,
        rem: np.ndarray,
        centre: np.ndarray | None,
        centre_error: np.ndarray | None,
    ) -> None:
        self.vertices, self.rem = vertices, rem
        self.centre, self.centre_error = centre, centre_error
        self.order = vertices.ndim - 2
        self.k = self.order - 2  # the axes given unit vectors by cones
        self.n = vertices.shape[2]
        self.signs = np.array(list(itertools.product((-1.0, 1.0), repeat=self.n - 1)))
        self.others = np.array(
            [[j for j in range(self.n) if j != f] for f in range(self.n)], dtype=int
        )
        # ‖T_v‖_F: the Lipschitz constant of p ↦ T_v(p, …) (rounding of the corners)
        self.fro = np.sqrt(np.sum(vertices * vertices, axis=tuple(range(2, vertices.ndim))))

    def run(self, level: float, rtol: float, budget: int) -> tuple[np.ndarray, np.ndarray, int]:
        owners = self.vertices.shape[0]
        n, k = self.n, self.k
        faces = np.array(list(itertools.product(range(n), repeat=k)), dtype=int)  # (F, K)
        nf = faces.shape[0]
        owner = np.repeat(np.arange(owners), nf)
        face = np.tile(faces, (owners, 1))
        lo = -np.ones((owner.size, k, n - 1))
        hi = np.ones((owner.size, k, n - 1))
        ub, found, psi = self._bound(owner, face, lo, hi)
        best = np.full(owners, -np.inf)
        np.maximum.at(best, owner, found)
        # the largest value of the function the cones bound (the corners' max, plus ‖R‖_σ)
        top = np.full(owners, -np.inf)
        np.maximum.at(top, owner, psi)
        spent = np.full(owners, nf)
        evaluated = owner.size
        while True:
            alive = ub >= np.maximum(best, top)[owner]
            owner, face, lo, hi, ub = owner[alive], face[alive], lo[alive], hi[alive], ub[alive]
            cover = np.full(owners, -np.inf)
            np.maximum.at(cover, owner, ub)
            # done where within rtol of what the cones can reach, or of the level
            goal = np.minimum(np.maximum(best, level), top) * (1 + rtol)
            open_ = (cover > goal) & (spent < budget)
            todo = np.nonzero(open_[owner] & (ub > goal[owner]))[0]
            if not todo.size:
                break
            todo = todo[np.argsort(-ub[todo])][:CONE_BATCH]
            width = (hi[todo] - lo[todo]).reshape(todo.size, -1)
            dim = np.argmax(width, axis=1)
            axis, coord = dim // (n - 1), dim % (n - 1)
            rows = np.arange(todo.size)
            cut = 0.5 * (lo[todo, axis, coord] + hi[todo, axis, coord])
            left_hi, right_lo = hi[todo].copy(), lo[todo].copy()
            left_hi[rows, axis, coord] = cut
            right_lo[rows, axis, coord] = cut
            c_owner = np.concatenate([owner[todo], owner[todo]])
            c_face = np.concatenate([face[todo], face[todo]])
            c_lo = np.concatenate([lo[todo], right_lo])
            c_hi = np.concatenate([left_hi, hi[todo]])
            c_ub, c_found, c_psi = self._bound(c_owner, c_face, c_lo, c_hi)
            c_ub = np.minimum(c_ub, np.concatenate([ub[todo], ub[todo]]))  # inside the parent
            np.maximum.at(best, c_owner, c_found)
            np.maximum.at(top, c_owner, c_psi)
            np.add.at(spent, c_owner, 1)
            evaluated += c_owner.size
            keep = np.ones(owner.size, dtype=bool)
            keep[todo] = False
            owner = np.concatenate([owner[keep], c_owner])
            face = np.concatenate([face[keep], c_face])
            lo = np.concatenate([lo[keep], c_lo])
            hi = np.concatenate([hi[keep], c_hi])
            ub = np.concatenate([ub[keep], c_ub])
        cover = np.full(owners, -np.inf)
        np.maximum.at(cover, owner, ub)
        return np.maximum(cover, best), best, evaluated

    def _directions(
        self, face: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per cone and coned axis: projected corners (C, K, A, n), centre direction (C, K, n)
        and whether every corner lies in front of the tangent plane (C,)."""
        cn, k, n = face.shape[0], self.k, self.n
        mid = 0.5 * (lo + hi)
        rad = np.maximum(hi - mid, mid - lo)
        corners = mid[:, :, None, :] + self.signs[None, None] * rad[:, :, None, :]
        na = corners.shape[2]
        w = np.ones((cn, k, na, n))
        wc = np.ones((cn, k, n))
        idx = self.others[face]  # (C, K, n − 1)
        np.put_along_axis(w, np.broadcast_to(idx[:, :, None, :], (cn, k, na, n - 1)), corners, 3)
        np.put_along_axis(wc, idx, mid, 2)
        c = wc / np.linalg.norm(wc, axis=2, keepdims=True)
        dots = np.einsum("ckan,ckn->cka", w, c)
        front = np.all(dots > 0, axis=(1, 2))
        proj = w / np.where(dots > 0, dots, 1.0)[..., None]
        return proj, c, front

    def _bound(
        self,
        owner: np.ndarray,
        face: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        *,
        corners: bool = True,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each cone's bound (module docstring), the centre array's value at the cone's
        direction and max_v σmax(T_v(c, …)) + ‖R‖_σ there (both rounded down; the latter
        only with ``corners``, else −inf)."""
        proj, c, front = self._directions(face, lo, hi)
        t = self.vertices[owner]  # (C, V, n, …)
        vals, errs = _contract(t, proj)  # (C, V, A^K, n, n)
        cn = owner.size
        mats = vals.reshape(-1, self.n, self.n)
        sig = functional_upper("norm", mats) + norm_bound(errs.reshape(-1, self.n, self.n))
        sig = sig.reshape(cn, t.shape[1], -1)
        plen = np.max(np.linalg.norm(proj, axis=3), axis=2)  # (C, K)
        moved = self.fro[owner] * (4 * self.n * _EPS * self.k * np.prod(plen, axis=1))[:, None]
        ub = np.max(sig + moved[:, :, None], axis=(1, 2)) + self.rem[owner]
        ub = np.where(front, ub * (1 + 2 * _EPS), np.inf)
        psi = np.full(cn, -np.inf)
        if corners:
            psi = _sigma_down(t, c).max(axis=1) + self.rem[owner]
        found = np.full(cn, -np.inf)
        if self.centre is not None:
            found = _sigma_down(self.centre[owner][:, None], c)[:, 0]
            if self.centre_error is not None:
                found = found - self.centre_error[owner]
        return ub, found, psi


def _sigma_down(t: np.ndarray, c: np.ndarray) -> np.ndarray:
    """σmax(T_v(c_1, …, c_K, ·, ·)) of t (C, V, n, …) at unit directions c (C, K, n), for
    each v, rounded down (c is unit to rounding only: a relative (n + 2)ε per axis)."""
    at, err = _contract(t, c[:, :, None, :])
    cn, nv, n = t.shape[0], t.shape[1], t.shape[2]
    at, err = at.reshape(cn * nv, n, n), err.reshape(cn * nv, n, n)
    sv = np.linalg.svd(at, compute_uv=False)[:, 0]
    k = c.shape[1]
    sv = sv * (1 - (k * (n + 2) + 2) * _EPS) - 2 * rounding_margin(at) - norm_bound(err)
    return sv.reshape(cn, nv)


def _contract(t: np.ndarray, proj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_v(p_1, …, p_K, ·, ·) for every corner v and every choice of projected corners.

    ``t`` (C, V, n, …) of order K + 2, ``proj`` (C, K, A, n): (C, V, A^K, n, n) and an
    entrywise bound of the rounding, γ·Σ|p||T| (module docstring).
    """
    cn, nv = t.shape[:2]
    k, n = proj.shape[1], t.shape[2]
    x, a = t, np.abs(t)
    for axis in range(k):
        x = _step(x, proj[:, axis], axis)
        a = _step(a, np.abs(proj[:, axis]), axis)
    gamma = (k * n + 2) * _EPS
    return x.reshape(cn, nv, -1, n, n), gamma * a.reshape(cn, nv, -1, n, n)


def _step(x: np.ndarray, p: np.ndarray, axis: int) -> np.ndarray:
    """Contract the first tensor axis of x (C, V, [A^axis,] n, …) with each of p's A vectors."""
    cn, nv = x.shape[:2]
    if axis == 0:
        x = x[:, :, None]  # a combination axis of length 1
    combos = x.shape[2]
    rest = x.shape[4:]
    out = np.einsum("cvbn...,can->cvba...", x, p)
    return out.reshape(cn, nv, combos * p.shape[1], *rest)
