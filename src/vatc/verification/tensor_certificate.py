"""A tighter certified bound of a tensor's spectral norm than a flattening: rank-one certificates.

c1 (5) and c2 (7) are spectral norms of tensors, ‖T‖_σ = sup |T(y_1, …, y_r)| over unit
vectors. A flattening's spectral norm bounds it (:mod:`.tensor_norm`), but it is a sup over
*every* unit vector of the column space, not only over the products w ⊗ z the multilinear form
sees, and on the UR5 it is 18–19 % above the norm at c1's and c2's maximisers. This module
removes most of that with a certificate S that vanishes on products.

**The bound.** Group T's axes into "others" (the rows of a flattening F) and a product side of
two groups of sizes m1, m2 (the columns, indexed by pairs (a, b) ∈ [m1] × [m2]). For unit
vectors the multilinear form is T(…) = xᵀ F (w ⊗ z) with x a unit vector of the rows (a
product of the others' unit vectors is one), so |T(…)| ≤ |F b| with b = w ⊗ z, and for every
symmetric S with bᵀ S b = 0 on all products b,

    |F b|² = bᵀ (FᵀF + S) b ≤ λmax(FᵀF + S),  hence  ‖T‖_σ ≤ √λmax(FᵀF + S).       (*)

S = W − W^Γ has that property for every symmetric W, W^Γ[(a, b), (a', b')] = W[(a, b'),
(a', b)] the partial transpose on the second factor: bᵀ W^Γ b = Σ W[(a, b'), (a', b)] w_a z_b
w_a' z_b' = bᵀ W b (rename b ↔ b'). S = 0 is the flattening; the best S is the dual of the
relaxation max ⟨FᵀF, X⟩ over X ⪰ 0, tr X = 1, X^Γ = X, exact at the maximisers measured
(docs/verification.md). Any S gives a valid bound: how well :func:`descend` finds it only
changes the bound's tightness, never its validity.

**In floating point.** S is formed as fl(W − W^Γ) from an exactly symmetric W (½(W₀ + W₀ᵀ)
is: a sum commutes in floats). Then S^Γ = −S exactly, since fl(x − y) = −fl(y − x), and S is
symmetric, so bᵀ S b = 0 holds for S's float entries as real numbers: the rounding left is
that of FᵀF (≤ (R + 2)ε‖F‖_F², R the rows), of adding S (≤ 2ε‖K‖_F for K = fl(FᵀF + S))
and of LAPACK's λmax (the margin of :func:`.tensor_norm.root_of_top`).

**Over a box** (corner arrays T_v whose hull holds the affine part, and an entrywise
remainder E, as :func:`.tensor_norm.chosen_flattening_bound` takes them): T ↦ λmax(F(T)ᵀF(T)
+ S) is a sup over unit b of convex quadratics of T, hence convex, so its max over the hull is
at a corner; the remainder adds ‖R‖_σ ≤ the least flattening norm of E
(:func:`.tensor_norm.remainder_norm`): :func:`certificate_bound`.

**Two-sided** (:func:`two_sided_groupings`; 4-tensors such as c2's, where both the rows
(k, l) and the columns (i, j) of F are products). For unit products a = y ⊗ v, b = w ⊗ z and
symmetric S_a, S_b vanishing on the products of their side (each S_a^Γ = −S_a, S_b^Γ = −S_b),
H = [[S_a, F], [Fᵀ, S_b]] has [a; b]ᵀ H [a; b] = 2 aᵀ F b and |[a; b]|² = 2, so

    |T(y, v, w, z)| = |aᵀ F b| ≤ λmax(H)                                              (**)

(b → −b is a product too, so the sup of aᵀFb over products is that of its absolute value).
S_a = S_b = 0 gives σmax(F), the flattening; (**) relaxes neither side to every unit vector,
where (*) keeps the row side x free: at the relative-angle 4-link arm's c2 maximiser q = 0
(*) is 3.23 % above power iteration for its best grouping, (**) 0.013 % (90 steps). In floats H's
entries are F's and the exact S_a, S_b themselves (no arithmetic), so the rounding left is
LAPACK's λmax (:func:`.tensor_norm.rounding_margin`). λmax(H) is a sup over unit vectors of
affine functions of F, hence convex in T: the corner argument above holds for it as well.

**Finding S** (:func:`descend`): λmax is smoothed, f_μ(S) = μ log Σ_i exp(λ_i(FᵀF + S)/μ),
whose gradient in S is Y = V diag(softmax(λ/μ)) Vᵀ; projected on the certificates ({S
symmetric: S^Γ = −S}, an orthogonal projection since Γ is an isometric involution) it is
½(Y − Y^Γ). Accelerated gradient steps of length μ (f_μ's gradient is 1/μ-Lipschitz), μ
decreasing from a tenth of λmax(FᵀF) to 1e-5 of it in three stages, each restarted at the
best iterate (45 steps in all; at the UR5's maximisers c1's certificate is 0.07 % above
the attained value, c2's 0.13 %, where the relaxation's own value is 0.1 % above). For (**)
(:func:`descend`) the same descent runs on λmax(H), the gradient's diagonal blocks each
projected on their side's certificates and its off-diagonal blocks dropped (F is fixed).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from vatc.verification.tensor_norm import (
    flatten,
    functional_upper,
    remainder_norm,
    root_of_top,
)

_EPS = np.finfo(float).eps
ITERATIONS = 45  # gradient steps per certificate (all stages)
TWO_SIDED_ITERATIONS = 90  # the same for (**) (4-link c2 search: 45 end at 1.4 %, 90 at 0.27 %)
STAGES = 3  # values of μ
MU_START, MU_END = 0.1, 1e-5  # μ relative to λmax(FᵀF)
#: how much less (relative) a two-sided value must be to be preferred (:func:`best_grouping`)
TWO_SIDED_PREFERENCE = 0.005
SIZE_LIMIT = 64  # largest product side m1·m2 offered (a (m1·m2)² eigenproblem per corner)
_CORNER_CELLS = 1 << 22  # floats of the (K per corner) stack at a time (memory only)


@dataclass(frozen=True)
class Grouping:
    """Axes ``others`` make the rows of the flattening, the rest (in increasing order) the
    product side: its first axis is the first factor (m1), the others together the second."""

    others: tuple[int, ...]
    shape: tuple[int, ...]
    #: (**) of the module docstring: the rows are a product too (first factor ``others[0]``,
    #: the second the other row axes) and get their own certificate
    two_sided: bool = False

    @property
    def product(self) -> tuple[int, ...]:
        return tuple(a for a in range(len(self.shape)) if a not in self.others)

    @property
    def rows(self) -> tuple[int, int]:
        """The row side's factors (r1, r2) (two-sided groupings)."""
        first = self.shape[self.others[0]]
        return first, math.prod(self.shape[a] for a in self.others[1:])

    @property
    def m1(self) -> int:
        return self.shape[self.product[0]]

    @property
    def m2(self) -> int:
        return math.prod(self.shape[a] for a in self.product[1:])

    def matrix(self, t: np.ndarray) -> np.ndarray:
        """F of each tensor of the batch t (B, *shape): (B, rows, m1·m2)."""
        return flatten(t, self.others)

    def base(self, f: np.ndarray) -> np.ndarray:
        """The matrix the certificate is added to: FᵀF for (*), [[0, F], [Fᵀ, 0]] for (**)."""
        if not self.two_sided:
            return gram(f)
        b, r, m = f.shape
        h = np.zeros((b, r + m, r + m))
        h[:, :r, r:] = f
        h[:, r:, :r] = np.swapaxes(f, 1, 2)
        return h

    def project(self, y: np.ndarray) -> np.ndarray:
        """The orthogonal projection on the certificates ((*): S^Γ = −S; (**): block
        diagonal, each side's block so): ½(Y − Y^Γ) per side."""
        if not self.two_sided:
            return 0.5 * (y - partial_transpose(y, self.m1, self.m2))
        r = math.prod(self.rows)
        out = np.zeros_like(y)
        for part, (f1, f2) in ((slice(None, r), self.rows), (slice(r, None), (self.m1, self.m2))):
            block = y[:, part, part]
            out[:, part, part] = 0.5 * (block - partial_transpose(block, f1, f2))
        return out

    def exact(self, z: np.ndarray) -> np.ndarray:
        """The certificate near z in the exact form of :func:`exact_certificate` (per side)."""
        if not self.two_sided:
            return exact_certificate(0.5 * z, self.m1, self.m2)
        r = math.prod(self.rows)
        out = np.zeros_like(z)
        for part, (f1, f2) in ((slice(None, r), self.rows), (slice(r, None), (self.m1, self.m2))):
            # S = W − W^Γ with W = ½S is S again where S^Γ = −S (up to the iterates' rounding)
            out[:, part, part] = exact_certificate(0.5 * z[:, part, part], f1, f2)
        return out

    def values(self, f: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The certified value (*) or (**) per matrix of the batch f with certificate s,
        rounded up: ≥ the norm of every tensor whose flattening is F."""
        if not self.two_sided:
            return certified_values(f, s)
        h = self.base(f) + s  # exact: the blocks do not overlap (adding zeros)
        top = functional_upper("lmax", h)  # h symmetric: λmax with LAPACK's margin
        return np.where(np.isnan(top), np.inf, top)


def groupings(shape: tuple[int, ...]) -> tuple[Grouping, ...]:
    """The groupings with a product side of two axes or more (at most :data:`SIZE_LIMIT`
    columns; of three axes the first factor is one axis, the second the other two)."""
    order = len(shape)
    out = []
    for size in range(1, order - 1):
        for others in itertools.combinations(range(order), size):
            g = Grouping(others, tuple(shape))
            if g.m1 * g.m2 <= SIZE_LIMIT:
                out.append(g)
    return tuple(out) + two_sided_groupings(shape)


def two_sided_groupings(shape: tuple[int, ...]) -> tuple[Grouping, ...]:
    """(**) for each split of the axes into two sides of two axes or more (each side at most
    :data:`SIZE_LIMIT`; up to exchanging the sides, axis 0 on the row side)."""
    order = len(shape)
    out = []
    for size in range(2, order - 1):
        for others in itertools.combinations(range(order), size):
            g = Grouping(others, tuple(shape), two_sided=True)
            if 0 in others and max(math.prod(g.rows), g.m1 * g.m2) <= SIZE_LIMIT:
                out.append(g)
    return tuple(out)


def partial_transpose(x: np.ndarray, m1: int, m2: int) -> np.ndarray:
    """X^Γ of each matrix of the batch x (B, m1·m2, m1·m2): the second factor's indices swapped."""
    b = x.shape[0]
    y = x.reshape(b, m1, m2, m1, m2)
    return np.swapaxes(y, 2, 4).reshape(b, m1 * m2, m1 * m2)


def exact_certificate(w: np.ndarray, m1: int, m2: int) -> np.ndarray:
    """S = fl(W − W^Γ) with W = ½(w + wᵀ): symmetric with S^Γ = −S exactly (module docstring)."""
    sym = 0.5 * (w + np.swapaxes(w, 1, 2))
    return sym - partial_transpose(sym, m1, m2)


def gram(f: np.ndarray) -> np.ndarray:
    """FᵀF of each matrix of the batch f (B, R, m)."""
    return np.swapaxes(f, 1, 2) @ f


def descend(base: np.ndarray, grouping: Grouping, *, iterations: int = ITERATIONS) -> np.ndarray:
    """The certificate of ``grouping`` making λmax(base + S) small, per matrix of the batch
    ``base`` (:meth:`Grouping.base`): the method of the module docstring, for (*) and (**) alike
    (the gradient projected by :meth:`Grouping.project`, the result made exact by
    :meth:`Grouping.exact`)."""
    b = base.shape[0]
    scale = np.maximum(np.linalg.eigvalsh(base)[:, -1], 1e-300)
    best = np.zeros_like(base)
    best_top = np.full(b, np.inf)
    per = max(1, iterations // STAGES)
    for mu_rel in np.geomspace(MU_START, MU_END, STAGES):
        mu = mu_rel * scale
        z, prev, t = best.copy(), best.copy(), 1.0
        for _ in range(per):
            w, v = np.linalg.eigh(base + z)
            top = w[:, -1]
            better = top < best_top
            best[better], best_top[better] = z[better], top[better]
            p = np.exp((w - top[:, None]) / mu[:, None])
            p /= np.sum(p, axis=1, keepdims=True)
            y = (v * p[:, None, :]) @ np.swapaxes(v, 1, 2)
            step = z - mu[:, None, None] * grouping.project(y)
            t_next = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
            z = step + ((t - 1.0) / t_next) * (step - prev)
            prev, t = step, t_next
    return grouping.exact(best)


def certified_values(f: np.ndarray, s: np.ndarray) -> np.ndarray:
    """√λmax(FᵀF + S) per matrix of the batch f (B, R, m), certificate s (B, m, m), rounded
    up (module docstring): ≥ the norm of every tensor whose flattening is F."""
    rows = f.shape[1]
    k = gram(f) + s
    fro2 = np.sum(f * f, axis=(1, 2))
    err = (rows + 2) * _EPS * fro2 + 2 * _EPS * np.sqrt(np.sum(k * k, axis=(1, 2)))
    out = root_of_top(k, err)
    return np.where(np.isnan(out), np.inf, out)


def certificate_bound(
    vertices: np.ndarray, remainder: np.ndarray, s: np.ndarray, grouping: Grouping
) -> np.ndarray:
    """Per box (vertices (B, V, *shape), remainder (B, *shape), certificate s (B, m, m)):
    max over its corners of (*) plus ‖R‖_σ ≥ sup over the box of ‖T‖_σ (module docstring)."""
    b, nv, shape = vertices.shape[0], vertices.shape[1], vertices.shape[2:]
    m = s.shape[1]
    step = max(1, _CORNER_CELLS // (nv * m * m))
    top = np.empty(b)
    for lo in range(0, b, step):
        sel = slice(lo, min(b, lo + step))
        nb = vertices[sel].shape[0]
        f = grouping.matrix(vertices[sel].reshape(nb * nv, *shape))
        values = grouping.values(f, np.repeat(s[sel], nv, axis=0))
        top[sel] = values.reshape(nb, nv).max(axis=1)
    upper = top + remainder_norm(remainder)
    return np.where(np.isnan(upper), np.inf, upper)


def certify_points(
    t: np.ndarray, grouping: Grouping, *, iterations: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Certificates made at each tensor of the batch t (B, *shape) and the certified value
    there (rounded up): (S (B, m, m), value (B,)); m = m1·m2 for (*), rows + m1·m2 for (**).
    ``iterations``: :data:`ITERATIONS` or :data:`TWO_SIDED_ITERATIONS` unless given."""
    if iterations is None:
        iterations = TWO_SIDED_ITERATIONS if grouping.two_sided else ITERATIONS
    f = grouping.matrix(t)
    s = descend(grouping.base(f), grouping, iterations=iterations)
    return s, grouping.values(f, s)


def best_grouping(t: np.ndarray, *, iterations: int | None = None) -> Grouping | None:
    """The grouping of :func:`groupings` with the least certified value at the tensor t
    (*shape), or None where none is offered (order < 3, or product sides too large).

    A two-sided grouping (**) has to be less than the best one-sided (*) by the factor
    1 − :data:`TWO_SIDED_PREFERENCE`: its eigenproblems are (rows + m1·m2)² against (m1·m2)²
    per corner (UR5's c2: 72 against 36, where (*) is already 0.13 % above the value reached
    at the level sample and (**) 0.015 %; the relative 4-link arm's c2: 3.2 % against 0.01 %).
    """
    options = groupings(t.shape) if t.ndim >= 3 else ()
    best: dict[bool, tuple[float, Grouping | None]] = {False: (np.inf, None), True: (np.inf, None)}
    for g in options:
        value = float(certify_points(t[None], g, iterations=iterations)[1][0])
        if value < best[g.two_sided][0]:
            best[g.two_sided] = (value, g)
    (one, one_g), (two, two_g) = best[False], best[True]
    if two_g is not None and (one_g is None or two < one * (1 - TWO_SIDED_PREFERENCE)):
        return two_g
    return one_g
