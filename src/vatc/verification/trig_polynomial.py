"""Arrays of q that are trigonometric polynomials: exact coefficients and box expansions.

Steps 1 and 2 of the ``verified PD`` method (:mod:`.verified_pd`), kept apart so that any
array of the model whose entries are trigonometric polynomials of the joint angles can use
them:

1. :func:`trig_degrees` walks the instruction list of a CasADi Function and bounds, per
   output entry and joint, the degree in (cos q_k, sin q_k); :class:`TrigMass` samples M(q)
   on a 5^d grid in interval arithmetic and recovers every coefficient with a rigorous
   error bound.
2. :meth:`TrigMass.expand` writes M(c + δ) on a box c ± r as a part affine in
   (s_k, u_k) = (sin δ_k, 1 − cos δ_k) on each axis (kept exactly) plus a remainder bounded
   entrywise; :func:`_arc_triangle` and :func:`vertex_matrices` give the corners of the
   product of triangles that hold the arcs.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from vatc.verification import intervals as iv

_EPS = np.finfo(float).eps
MAX_DEGREE = 2  # the grid of five samples per joint resolves degree ≤ 2
_GRID = 2 * MAX_DEGREE + 1
_UNBOUNDED = 1 << 20  # degree of an expression that is no trigonometric polynomial of q


class _Linear:
    """An integer combination Σ c_k q_k (+ a constant) of the joint angles, in the walk."""

    def __init__(self, coefs: np.ndarray) -> None:
        self.coefs = coefs


def trig_degrees(f: ca.Function, input_index: int = 0, *, sums: bool = False) -> np.ndarray:
    """Degree bounds (outputs' entries × input entries) of f as a trig polynomial of the input.

    Entries of value ≥ :data:`_UNBOUNDED` mean "not a trigonometric polynomial" (e.g. a joint
    angle used outside sin/cos). Other inputs are treated as constants (degree 0). ``sums``:
    sin/cos of ±q_i ± q_j ± … (+ a constant; relative-angle planar arms) count degree 1 in
    each joint of the sum (cos(q_i + q_j) = cos q_i cos q_j − sin q_i sin q_j); a coefficient
    other than ±1 stays "not a polynomial" (the 5-point grid resolves degree ≤ 2 only).
    """
    n = f.size1_in(input_index) * f.size2_in(input_index)
    zero = np.zeros(n, dtype=np.int64)
    work: dict[int, np.ndarray | _Linear] = {}  # slot -> degrees, or a linear form of q
    rows = f.sparsity_out(0).find()
    out = np.zeros((f.numel_out(0), n), dtype=np.int64)

    def degree(v: np.ndarray | _Linear) -> np.ndarray:
        if isinstance(v, np.ndarray):
            return v
        return np.where(v.coefs != 0, _UNBOUNDED, 0)

    def angle(v: np.ndarray | _Linear) -> bool:
        """sin/cos of it is a trigonometric polynomial of degree ≤ 1 per joint."""
        if not isinstance(v, _Linear):
            return False
        if sums:
            return bool(np.all(np.abs(v.coefs) <= 1))
        return int(np.sum(v.coefs != 0)) == 1 and int(v.coefs.sum()) == 1  # a bare q_k

    def linear(op: int, ins: list[int]) -> _Linear | None:
        """±, − of linear forms and constants (degree 0) as a linear form (``sums`` only)."""
        if not sums or op not in (ca.OP_ADD, ca.OP_SUB, ca.OP_NEG):
            return None
        vals = [work[i] for i in ins]
        if not any(isinstance(v, _Linear) for v in vals):
            return None
        if any(isinstance(v, np.ndarray) and v.any() for v in vals):
            return None  # a term that depends on q otherwise
        c = [v.coefs if isinstance(v, _Linear) else zero for v in vals]
        if op == ca.OP_NEG:
            return _Linear(-c[0])
        return _Linear(c[0] + c[1] if op == ca.OP_ADD else c[0] - c[1])

    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = list(f.instruction_input(k))
        outs = list(f.instruction_output(k))
        if op == ca.OP_INPUT:
            if ins[0] == input_index:
                e = zero.copy()
                e[ins[1]] = 1
                work[outs[0]] = _Linear(e)
            else:
                work[outs[0]] = zero
        elif op == ca.OP_CONST:
            work[outs[0]] = zero
        elif op == ca.OP_OUTPUT:
            if outs[0] == 0:
                out[rows[outs[1]]] = degree(work[ins[0]])
        elif op in (ca.OP_SIN, ca.OP_COS) and angle(work[ins[0]]):
            work[outs[0]] = np.abs(work[ins[0]].coefs).astype(np.int64)  # type: ignore[union-attr]
        elif (lin := linear(op, ins)) is not None:
            work[outs[0]] = lin
        else:
            a = degree(work[ins[0]])
            b = degree(work[ins[1]]) if len(ins) > 1 else zero
            if op in (ca.OP_ADD, ca.OP_SUB):
                r = np.maximum(a, b)
            elif op == ca.OP_MUL:
                r = a + b
            elif op in (ca.OP_NEG, ca.OP_TWICE):
                r = a
            elif op == ca.OP_SQ:
                r = 2 * a
            elif op == ca.OP_DIV and not b.any():
                r = a  # by a constant
            else:  # any other operation keeps a polynomial only where q does not enter
                r = np.where((a > 0) | (b > 0), _UNBOUNDED, 0)
            work[outs[0]] = np.minimum(r, _UNBOUNDED)
    return out


# basis {1, cos, sin, cos 2·, sin 2·} of q_k sampled at q_j = 2πj/5: V[j, b]; its inverse
_NODES = 2 * np.pi * np.arange(_GRID) / _GRID
_V = np.stack(
    [np.ones(_GRID), np.cos(_NODES), np.sin(_NODES), np.cos(2 * _NODES), np.sin(2 * _NODES)], 1
)
_F = np.linalg.inv(_V)  # exact: a scaled DFT (rows 1/5, 2cos/5, 2sin/5); error bounded below
# from the basis of δ {1, cos δ, sin δ, cos 2δ, sin 2δ} to {1, s, u, su, u²}
_TO_SU = np.array(
    [
        [1.0, 1.0, 0.0, 1.0, 0.0],  # 1
        [0.0, 0.0, 1.0, 0.0, 2.0],  # s
        [0.0, -1.0, 0.0, -4.0, 0.0],  # u
        [0.0, 0.0, 0.0, 0.0, -2.0],  # su
        [0.0, 0.0, 0.0, 2.0, 0.0],  # u²
    ]
)


def _contract(t: np.ndarray, mats: Sequence[np.ndarray]) -> np.ndarray:
    """t (B, m_1, …, m_a, E) (or (m_1, …, m_a, E), shared by the batch) with ``mats[k]``
    (B, m'_k, m_k): t ×_k mats[k] on each of the a axes.

    Cyclic: each step contracts the leading grid axis and appends the result, so after a
    steps the axes are (B, E, m'_1, …, m'_a) in the original order.
    """
    sizes = [m.shape[-1] for m in mats]
    out = [m.shape[-2] for m in mats]
    b = mats[0].shape[0] if mats else t.shape[0]
    shared = t.ndim == len(sizes) + 1  # no batch axis: broadcast in the first product
    for k, m in enumerate(mats):
        if shared and k == 0:
            t = t.reshape(sizes[0], -1).T @ np.swapaxes(m, 1, 2)
        else:
            t = t.reshape(b, sizes[k], -1)
            t = np.swapaxes(t, 1, 2) @ np.swapaxes(m, 1, 2)
    return t.reshape(b, -1, *out)


class TrigArray:
    """Entries (E,) of an array of q that are exact trigonometric polynomials (step 1).

    ``coef`` (E, 5, …, 5): the coefficients of each entry over the joints ``active`` (d of
    the n), basis {1, cos, sin, cos 2·, sin 2·} per joint; ``degrees`` (E, d) each entry's
    degree per active joint (coefficients of higher harmonics are exactly 0);
    ``coef_err`` (E,) ≥ Σ_α |computed − true coefficient| (so ≥ the entry's error anywhere).
    """

    def __init__(
        self,
        n: int,
        active: np.ndarray,
        degrees: np.ndarray,
        coef: np.ndarray,
        coef_err: np.ndarray,
    ) -> None:
        self.n = n
        self.active = np.asarray(active, dtype=np.int64)
        self.d = self.active.size
        self.degrees = np.asarray(degrees, dtype=np.int64).reshape(coef.shape[0], self.d)
        self.coef = coef
        self.coef_err = coef_err
        # equal entries (M's symmetry, the tensors' symmetries, zeros) are expanded once:
        # ``distinct`` one entry of each kind, ``inverse`` every entry's kind
        e = coef.shape[0]
        key = np.concatenate([coef.reshape(e, -1), coef_err[:, None], self.degrees], axis=1)
        _, self.distinct, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        self.inverse = inverse.ravel()
        coef_d, degrees_d = coef[self.distinct], self.degrees[self.distinct]
        # entries grouped by their degree per joint: a coefficient of a higher harmonic than
        # the degree walk allows is exactly 0 (kept 0; its computed error stays in coef_err),
        # so each group is expanded over its own joints only, 3 harmonics where the degree is 1
        self.groups = [
            _Group(coef_d, np.nonzero((degrees_d == g).all(axis=1))[0], g)
            for g in np.unique(degrees_d, axis=0)
        ]

    @classmethod
    def sample(
        cls,
        f: ca.Function,
        p_value: np.ndarray,
        select: np.ndarray | None = None,
        *,
        sums: bool = False,
    ) -> TrigArray:
        """The entries ``select`` (default all) of f(q, p)'s first output, from a 5^d grid.

        Raises ValueError where the degree walk (:func:`trig_degrees`) finds an entry that is
        no trigonometric polynomial of degree ≤ 2 per joint.
        """
        n = f.size1_in(0) * f.size2_in(0)
        rows = np.arange(f.numel_out(0)) if select is None else np.asarray(select)
        degrees = trig_degrees(f, 0, sums=sums)[rows]
        if degrees.max(initial=0) > MAX_DEGREE:
            raise ValueError("not a trigonometric polynomial of degree ≤ 2 per joint")
        active = np.nonzero(degrees.max(axis=0, initial=0) > 0)[0]
        d = active.size
        # the grid (5^d points; inactive joints at 0), evaluated in interval arithmetic
        grid = np.array(list(itertools.product(_NODES, repeat=d))).T if d else np.zeros((0, 1))
        qs = np.zeros((n, grid.shape[1]))
        qs[active] = grid
        lo, hi = iv.IntervalFunction(f)(iv.point(qs), iv.point(p_value))[0]
        mid, rad = 0.5 * (lo[rows] + hi[rows]), 0.5 * (hi[rows] - lo[rows])
        e = rows.size
        samples = mid.T.reshape(*([_GRID] * d), e)
        coef = _contract(samples[None], [_F[None]] * d)[0]  # (E, 5, …, 5)
        # error of the coefficients: the samples' radii and the transform's rounding (each
        # step a 5-term sum with ≤ 1 ulp per product and the inverse's own ≤ 8 ulp)
        grow = np.abs(_F) * (1 + 16 * _EPS) + 16 * _EPS
        # the nodes are floats, not 2πj/5: |Δq| ≤ 8ε·π moves an entry by at most its
        # Lipschitz constant (≤ 2·Σ|a_α| per joint) times that
        lipschitz = 2 * d * np.abs(coef).reshape(e, -1).sum(axis=1) * (8 * _EPS * np.pi)
        err_in = rad.T + 8 * (d + 1) * _EPS * np.abs(mid.T) + 2 * lipschitz
        err_in = err_in.reshape(*([_GRID] * d), e)
        coef_err = _contract(err_in[None], [grow[None]] * d)[0]
        # per entry: the coefficients' error moves an entry by at most Σ|error| (|b| ≤ 1)
        coef_err = coef_err.reshape(e, -1).sum(axis=1) * (1 + 1e-10)
        return cls(n, active, degrees[:, active], coef, coef_err)

    def take(self, index: np.ndarray) -> TrigArray:
        """The entries ``index`` (any order, repeats allowed) as an array of their own."""
        index = np.asarray(index, dtype=np.int64)
        return TrigArray(
            self.n, self.active, self.degrees[index], self.coef[index], self.coef_err[index]
        )

    def round_entries(self) -> np.ndarray:
        """The rounding bound of every entry at a box centre (E,)."""
        out = self.coef_err[self.distinct]
        for g in self.groups:
            out[g.entries] += g.lifted[:, 0]
        return out[self.inverse]

    def values(self, c: np.ndarray) -> np.ndarray:
        """The entries at points (active coordinates (d, B)): (B, E); rounding ≤ round_entries."""
        basis = np.stack([np.ones_like(c), np.cos(c), np.sin(c), np.cos(2 * c), np.sin(2 * c)])
        basis = np.moveaxis(basis, 0, -1).swapaxes(0, 1)  # (B, d, 5)
        out = np.zeros((c.shape[1], self.distinct.size))
        for g in self.groups:
            out[:, g.entries] = g.at(basis)
        return out[:, self.inverse]

    def expand_entries(
        self, lo: np.ndarray, hi: np.ndarray, *, distinct: bool = False
    ) -> tuple[np.ndarray, ...]:
        """Step 2 on boxes (active coordinates' corners, (d, B)): multi-affine terms, e, the arcs.

        Terms (B, 3^d, E): the coefficient of Π_k φ_(β_k)(δ_k), φ ∈ {1, s, u}, β in the order
        of ``itertools.product(range(3), repeat=d)`` (first the entries at c). e (B, E) ≥
        |T(c + δ) − Σ_β terms_β Π φ| plus every rounding so far. Arcs (B, d, 3, 3): per axis
        the values of (1, s, u) at the three corners of a triangle holding the arc
        {(sin δ, 1 − cos δ): |δ| ≤ r} (:func:`_arc_triangle`). ``distinct``: terms and e
        of the entries :attr:`distinct` only (E' of them; entry i is ``inverse[i]`` there).
        """
        d, b = self.d, lo.shape[1]
        c = 0.5 * (lo + hi)
        r = np.maximum(hi - c, c - lo)
        w = np.zeros((b, d, _GRID, _GRID))
        cs, sn = np.cos(c), np.sin(c)
        c2, s2 = np.cos(2 * c), np.sin(2 * c)
        w[:, :, 0, 0] = 1.0
        w[:, :, 1, 1], w[:, :, 1, 2] = cs.T, sn.T
        w[:, :, 2, 1], w[:, :, 2, 2] = -sn.T, cs.T
        w[:, :, 3, 3], w[:, :, 3, 4] = c2.T, s2.T
        w[:, :, 4, 3], w[:, :, 4, 4] = -s2.T, c2.T
        w = _TO_SU @ w
        arcs, s_max, u_max = _arc_triangle(r)
        sup = np.stack([np.ones_like(s_max), s_max, u_max, s_max * u_max, u_max * u_max], 1)
        e = self.distinct.size
        terms = np.zeros((b, 3**d, e))
        rem = np.zeros((b, e))
        for g in self.groups:
            t, m = g.expand(w, sup)
            terms[:, g.positions[:, None], g.entries[None]] = t
            rem[:, g.entries] = m
        rem = rem + self.coef_err[self.distinct]
        if distinct:
            return terms, rem, arcs
        return terms[:, :, self.inverse], rem[:, self.inverse], arcs


class TrigMass(TrigArray):
    """M(q) as an exact trigonometric polynomial in the joints it depends on (step 1).

    The entries are M's upper triangle (``rows``, ``cols``); the methods return symmetric
    matrices.
    """

    def __init__(
        self,
        entries: ca.SX,
        q: ca.SX,
        p: ca.SX,
        p_value: np.ndarray,
        n: int,
        *,
        sums: bool = False,
    ) -> None:
        f = ca.Function("mass_entries", [q, p], [entries])
        self.sums = sums  # sin/cos of sums of angles (relative-angle planar arms)
        self.rows, self.cols = np.triu_indices(n)
        place = np.zeros((n, n), dtype=np.int64)  # (i, j) → index of the upper entry
        place[self.rows, self.cols] = np.arange(self.rows.size)
        place[self.cols, self.rows] = np.arange(self.rows.size)
        self._full = place.ravel()
        upper = self.rows * n + self.cols  # column-major n×n: entry (i, j) at j·n + i, symmetric
        try:
            found = TrigArray.sample(f, p_value, upper, sums=sums)
        except ValueError:
            raise ValueError(
                "M(q) is not a trigonometric polynomial of degree ≤ 2 per joint"
            ) from None
        super().__init__(n, found.active, found.degrees, found.coef, found.coef_err)

    def matrix(self) -> TrigArray:
        """Every entry of M, (i, j) at i·n + j (C order), as a :class:`TrigArray`."""
        return self.take(self._full)

    @property
    def round_matrix(self) -> np.ndarray:
        """The rounding bound of every entry at a box centre, a symmetric matrix (n, n)."""
        return self._symmetric(self.round_entries()[None])[0]

    def at(self, c: np.ndarray) -> np.ndarray:
        """M at points (active coordinates (d, B)): (B, n, n); rounding ≤ :attr:`round_matrix`."""
        return self._symmetric(self.values(c))

    def expand(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`TrigArray.expand_entries` as symmetric matrices: terms (B, 3^d, n, n), e
        (B, n, n), the arcs (B, d, 3, 3)."""
        terms, rem, arcs = self.expand_entries(lo, hi)
        b, e = terms.shape[0], terms.shape[2]
        terms = self._symmetric(terms.reshape(-1, e)).reshape(b, -1, self.n, self.n)
        return terms, self._symmetric(rem), arcs

    def _symmetric(self, upper: np.ndarray) -> np.ndarray:
        """(B, E) upper-triangle entries to (B, n, n) symmetric matrices."""
        return upper[:, self._full].reshape(upper.shape[0], self.n, self.n)


# where the shift matrix S(c) (basis of q to basis of δ) can be non-zero (entries ≤ 1)
_SHIFT_PATTERN = np.array(
    [[1, 0, 0, 0, 0], [0, 1, 1, 0, 0], [0, 1, 1, 0, 0], [0, 0, 0, 1, 1], [0, 0, 0, 1, 1]], float
)


class _Group:
    """Entries of M with one degree per joint: their coefficients over their own joints."""

    def __init__(self, coef: np.ndarray, entries: np.ndarray, degree: np.ndarray) -> None:
        self.entries = entries
        self.axes = np.nonzero(degree > 0)[0]
        self.sizes = [2 * int(degree[k]) + 1 for k in self.axes]
        a = self.axes.size
        cut = tuple(slice(0, 2 * int(g) + 1) if g > 0 else 0 for g in degree)
        mine = coef[(entries,) + cut]  # (E_g, m_1, …, m_a)
        self.coef = np.ascontiguousarray(np.moveaxis(mine, 0, -1))  # grid first
        # the expansion's rounding in floats: ≤ 8a + 8 roundings per local coefficient of a
        # product of factors |W_k| ≤ |_TO_SU|·(the shift's pattern: |cos|, |sin| ≤ 1);
        # lifted once, weighted per box by the sup of each basis product
        pattern = np.abs(_TO_SU) @ _SHIFT_PATTERN
        bound_w = [pattern[None, :m, :m] for m in self.sizes]
        lifted = _contract(np.abs(self.coef)[None], bound_w)[0] if a else np.abs(mine)[:, None]
        self.lifted = lifted.reshape(entries.size, -1) * ((8 * a + 8) * _EPS * (1 + 1e-10))
        # local basis index per axis: 0 → 1, 1 → s, 2 → u, 3 → su, 4 → u²
        combos = list(itertools.product(*[range(m) for m in self.sizes]))
        local = np.array(combos, dtype=np.int64).reshape(len(combos), a)
        multi = np.all(local <= 2, axis=1)  # affine in (s_k, u_k) on each axis: kept exactly
        self.multi = np.nonzero(multi)[0]  # in the order of range(3)^a, axis 0 most significant
        self.positions = np.array(  # where each lands among the 3^d terms
            [
                sum(
                    int(v) * 3 ** (degree.size - 1 - int(k))
                    for k, v in zip(self.axes, row, strict=True)
                )
                for row in local[self.multi]
            ],
            dtype=np.int64,
        )
        self.weight = np.where(multi, 0.0, 1.0)
        self.count = local.shape[0]

    def at(self, basis: np.ndarray) -> np.ndarray:
        """The group's entries at points, basis (B, d, 5) the harmonics there: (B, E_g)."""
        if not self.axes.size:
            return np.broadcast_to(self.coef[None], (basis.shape[0], self.entries.size))
        mats = [basis[:, k, None, :m] for k, m in zip(self.axes, self.sizes, strict=True)]
        return _contract(self.coef, mats).reshape(basis.shape[0], -1)

    def expand(self, w: np.ndarray, sup: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The group's multi-affine terms (B, 3^a, E_g) and remainder (B, E_g).

        w (B, d, 5, 5): the factor _TO_SU·S(c) of each axis; sup (d, 5, B): the sup of |1|,
        |s|, |u|, |su|, |u²| per axis. The contraction runs on chunks of boxes and of entries
        (independent) of at most :data:`CHUNK_CELLS` coefficients a box and
        :data:`BATCH_CELLS` in all: the same sums as on the whole batch, in the cache and in
        products small enough that BLAS does not spread them over threads.
        """
        b, e = w.shape[0], self.entries.size
        if not self.axes.size:
            flat = np.broadcast_to(self.coef[None, None, :], (b, 1, e))
            return flat, np.broadcast_to(self.lifted[:, 0], (b, e))
        # sup of each product basis function: the outer product over the axes
        prod = np.ones((b, 1))
        for k, m in zip(self.axes, self.sizes, strict=True):
            prod = (prod[:, :, None] * sup[k, :m].T[:, None, :]).reshape(b, -1)
        prod = prod * (1 + (self.axes.size + 2) * _EPS)
        # the remainder's two dot products of N = count terms each are together one sum of
        # 2N terms: relative error ≤ γ_(2N) in any order of summation (chunks, einsum), and
        # γ_(2N) + ε (the product by gam) < 2(N + 4)ε
        gam = 1 + 2 * (self.count + 4) * _EPS
        high = prod * self.weight  # the terms of order ≥ 3 only
        mats = [w[:, k, :m, :m] for k, m in zip(self.axes, self.sizes, strict=True)]
        keep = (slice(None), slice(None), *(slice(0, 3) for _ in self.sizes))
        terms = np.empty((b, 3**self.axes.size, e))
        rem = np.empty((b, e))
        cols = max(1, min(e, CHUNK_CELLS // self.count))
        step = max(1, BATCH_CELLS // (self.count * cols))
        for s in range(0, b, step):
            boxes = slice(s, s + step)
            for j in range(0, e, cols):
                mine = slice(j, j + cols)
                flat = _contract(self.coef[..., mine], [m[boxes] for m in mats])
                multi = flat[keep]  # (B', E', 3, …, 3): affine in (s_k, u_k) on each axis
                terms[boxes, :, mine] = np.swapaxes(multi.reshape(*multi.shape[:2], -1), 1, 2)
                flat = np.abs(flat.reshape(*flat.shape[:2], -1))
                # Σ_β |flat_β| sup_β over the terms of order ≥ 3, and the rounding's share
                # (einsum's own loops: BLAS would spread these small products over threads)
                rem[boxes, mine] = np.einsum("bet,bt->be", flat, high[boxes]) + np.einsum(
                    "et,bt->be", self.lifted[mine], prod[boxes]
                )
        return terms, rem * gam


#: coefficients of one box per chunk of :meth:`_Group.expand`'s contraction (entries): each
#: matrix product (one a box) then has M·N·K ≤ 5·2^15, small enough that OpenBLAS keeps it
#: on one thread (measured: the same CPU with 1 and 2 threads; unchunked, with the 2 cores
#: busy, the threaded products cost 18 times the CPU: docs/benchmarks.md, "Per box")
CHUNK_CELLS = 1 << 15
#: coefficients of all boxes of a chunk (2 MB: in the cache)
BATCH_CELLS = 1 << 18


def _arc_triangle(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per axis (r (d, B) < π/2): (1, s, u) at a triangle's corners ⊇ the arc; sin r, 1 − cos r.

    The points (s, u) = (sin δ, 1 − cos δ), |δ| ≤ r < π/2, lie in the triangle with corners
    (±sin r, 1 − cos r) (the arc's ends) and (0, 1 − 1/cos r) (where the tangents at the ends
    meet): the circle is on one side of each tangent and of the chord. Rounded outward: with
    u = 2 sin²(r/2) (no cancellation) and apex −u/cos r, relative errors of a few ulp are
    covered by the factors (the corners' triangle then holds the exact one).
    """
    s = np.sin(r) * (1 + 32 * _EPS) + 1e-300
    u = 2 * np.sin(0.5 * r) ** 2 * (1 + 16 * _EPS) + 1e-300
    apex = -u / np.cos(r) * (1 + 16 * _EPS)
    b, d = r.shape[1], r.shape[0]
    arcs = np.zeros((b, d, 3, 3))
    arcs[:, :, :, 0] = 1.0
    arcs[:, :, 0, 1], arcs[:, :, 1, 1] = -s.T, s.T
    arcs[:, :, 0, 2], arcs[:, :, 1, 2], arcs[:, :, 2, 2] = u.T, u.T, apex.T
    return arcs, s, u


def vertex_values(terms: np.ndarray, arcs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Σ_β terms_β Π_k φ_(β_k) at each corner of the triangles' product: (B, 3^d, E), rounding.

    terms (B, 3^d, E) of :meth:`TrigArray.expand_entries`. The array is affine in (s_k, u_k)
    for each k, so a function of it that is convex (concave) attains its maximum (minimum)
    over the product of the triangles at a corner, one axis at a time. Corners in the order
    of ``itertools.product(range(3), repeat=d)``; rounding (B, E) the same at every corner.
    """
    b, d = arcs.shape[0], arcs.shape[1]
    e = terms.shape[-1]
    grid = terms.reshape(b, *([3] * d), e)
    mats = [arcs[:, k] for k in range(d)]
    verts = _contract(grid, mats).reshape(b, e, -1)
    # rounding: ≤ (8d + 8)ε of Σ_β |terms_β| Π_k max |φ_(β_k)| (the same at every corner)
    weight = basis_weights(np.abs(arcs).max(axis=2))
    spread = np.einsum("bt,bte->be", weight, np.abs(terms))
    return np.swapaxes(verts, 1, 2), (8 * d + 8) * _EPS * spread


def vertex_matrices(terms: np.ndarray, arcs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Σ_β terms_β Π_k φ_(β_k) at each corner of the triangles' product: (B, 3^d, …), rounding.

    terms (B, 3^d, …): matrices (n, n), or any other shape (e.g. their diagonals).

    The matrix is affine in (s_k, u_k) for each k, so λmin (concave in the matrix) attains its
    minimum over the product of the triangles at a corner, one axis at a time; likewise λmax
    its maximum. Corners in the order of ``itertools.product(range(3), repeat=d)``.
    """
    b, shape = terms.shape[0], terms.shape[2:]
    verts, spread = vertex_values(terms.reshape(b, terms.shape[1], -1), arcs)
    return verts.reshape(b, -1, *shape), spread.reshape(b, *shape)


def basis_weights(per_axis: np.ndarray) -> np.ndarray:
    """Π_k w_k(β_k) for every β of ``itertools.product(range(3), repeat=d)``: (B, 3^d).

    per_axis (B, d, 3): a bound of |1|, |s|, |u| on each axis (e.g. their max over the
    triangle's corners, or their sup on the arc); the product bounds |Π_k φ_(β_k)|.
    """
    b = per_axis.shape[0]
    weight = np.ones((b, 1))
    for k in range(per_axis.shape[1]):
        weight = (weight[:, :, None] * per_axis[:, k, None, :]).reshape(b, -1)
    return weight
