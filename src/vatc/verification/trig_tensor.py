"""αM, c1, c2 and cg of (4), (5), (7), (8) from exact trigonometric polynomials: ``trig q-box``.

The q-box method (:mod:`.matrix_bounds`) bounds the arrays ∂M, C, ∂C and ∂g on a box by
interval enclosures of their entries, which are wide on the boxes a search starts with
(docs/verification.md: the enclosure widths). Where M(q) and g(q) are trigonometric
polynomials (URDF serial arms; relative-angle planar arms through the degree walk's sums of
angles) this module keeps the expansion of :mod:`.trig_polynomial` instead:

1. **The arrays exactly.** M's coefficients (:class:`.TrigMass`, a 5^d grid of interval
   samples) determine those of every array of the table as linear maps: ∂/∂q_k acts on the
   basis of q_k alone (cos → −sin, sin → cos, cos 2· → −2 sin 2·, sin 2· → 2 cos 2·), so
   D[k, i, j] = ∂_k M_ij, the Christoffel array C(q, e_k)_ij = ½(∂_k M_ij + ∂_j M_ik −
   ∂_i M_kj) of (5) and ∂_l C are trig polynomials of M's degrees, no new sampling. Their
   coefficient errors follow: a derivative multiplies the summed error of an entry by its
   degree in that joint (the harmonics kept are those the degree walk allows), a sum adds
   the errors and its rounding. g(q) passes the same degree walk and is sampled the same
   way (degree ≤ 1 per joint for a serial chain), ∂g = its derivatives.
2. **On a box** c ± r every array is its part affine in (s_k, u_k) = (sin δ_k, 1 − cos δ_k)
   on each axis (kept exactly) plus a remainder bounded entrywise (:meth:`.TrigArray.
   expand_entries`, no interval dependency), (s_k, u_k) held by the arc's triangle.
3. **The norm.** The spectral norm of a tensor is at most that of each flattening (as in
   :mod:`.matrix_bounds`, whose flattening, norm and rounding helpers are used): convex in
   the array, so over the product of the triangles it is largest at one of the 3^d corners
   (affine in (s_k, u_k) for each k, one axis at a time); the remainder adds the norm of the
   flattened |E| (‖A + R‖₂ ≤ ‖A‖₂ + ‖|R|‖₂ ≤ ‖A‖₂ + ‖E‖₂). The bound is exact in the limit of
   small boxes except for the flattening's own looseness, reported as the method gap.
4. **Certificates** (c1, c2: :data:`CERTIFIED`). Where the flattening's looseness at the
   box centre (its value there over the value power iteration reaches) is larger than the
   box's spread (its bound over its value at the centre) and the bound is above the level
   (a value the norm reaches at 512 seeded random q), the box also gets the bound
   √λmax(FᵀF + S) of :mod:`.tensor_certificate` at the same corners (or, for c2 where the
   level sample finds it tighter, the two-sided λmax([[S_a, F], [Fᵀ, S_b]])), plus ‖R‖_σ,
   and keeps the least of the two (each holds for any certificate). S is made once per cell
   of a fixed grid (:data:`CELL` per joint) at the cell's centre and serves every box whose
   centre the cell holds: a function of the cell alone, so a box's bound depends on that box
   only.

A branch and bound (:func:`.branch_bound.search`, the loop of the other searches) over the
active joints (3^d starting boxes of radius π/3: the triangle needs r < π/2) converges when
its largest bound is within rtol of the best value at a box centre: the least of the
flattening's and the certificate's there, or the value reached where the flattening is
loose and the box got no certificate (so that "converged" is within rtol of the norm).
"""

from __future__ import annotations

import itertools
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vatc.verification.branch_bound import search
from vatc.verification.matrix_bounds import MatrixBoundResult, lower_value, reached_at
from vatc.verification.tensor_certificate import (
    Grouping,
    best_grouping,
    certificate_bound,
    certify_points,
)
from vatc.verification.tensor_norm import (
    all_flattenings,
    chosen_flattening_bound,
    least_flattening,
    remainder_norm,
)
from vatc.verification.trig_polynomial import TrigArray, TrigMass, vertex_values

_EPS = np.finfo(float).eps
METHOD = "trig q-box"
_CELLS = 1 << 21  # floats of corner arrays per chunk of boxes (memory, not the result)
# ∂/∂q on the basis {1, cos, sin, cos 2·, sin 2·}: new coefficient b from old _D_FROM[b]
_D_FROM = np.array([0, 2, 1, 4, 3])
_D_SCALE = np.array([0.0, 1.0, -1.0, 2.0, -2.0])  # exact in floats
#: the constants whose flattenings are loose at the maximiser (UR5: 18–19 %; relative-angle
#: planar arms 6–8 %): boxes get a rank-one certificate (:mod:`.tensor_certificate`); αM's
#: flattening is exact there (0.01 %)
CERTIFIED = ("c1", "c2")
LEVEL_SAMPLES = 512  # random q whose power-iteration values give the level (steering only)
#: the certificates' grid: a box's certificate is made at the centre of the cell of side
#: CELL (in every active joint) that holds the box's centre, once per cell (≤ CELL/2 = 0.065
#: per joint away: within 0.02 % of the best certificate at the UR5's c1 maximiser)
CELL = 2 * math.pi / 48
POOL = 4096  # certificates kept per search (memory only: a certificate is its cell's alone)


def derivative(arr: TrigArray, joint: int) -> TrigArray:
    """∂/∂q_joint of every entry: exact on the coefficients, error × the entry's degree."""
    e = arr.coef.shape[0]
    if joint not in arr.active:
        return TrigArray(
            arr.n, arr.active, np.zeros_like(arr.degrees), np.zeros_like(arr.coef), np.zeros(e)
        )
    a = int(np.nonzero(arr.active == joint)[0][0])
    moved = np.moveaxis(arr.coef, 1 + a, -1)
    coef = np.moveaxis(moved[..., _D_FROM] * _D_SCALE, -1, 1 + a)
    # |∂ basis| ≤ degree on the harmonics the entry keeps: Σ|error'| ≤ degree·Σ|error|
    k = arr.degrees[:, a]
    degrees = np.where((k > 0)[:, None], arr.degrees, 0)  # constant in q_joint: exactly 0
    return TrigArray(arr.n, arr.active, degrees, coef, arr.coef_err * k)


def second_harmonics(arr: TrigArray) -> np.ndarray:
    """Per active joint k (d,): ‖(Σ_(α: α_k ∈ {cos 2·, sin 2·}) |a_α|)_entries‖₂.

    On a box only the second harmonics of q_k leave terms in s_k u_k and u_k² (cos 2δ =
    1 − 4u + 2u², sin 2δ = 2s − 2su), and every other factor is at most 1, so this times
    2(|s|u + u²) is about what axis k puts into the remainder: the search splits there
    too (a steering estimate only; the bounds never use it).
    """
    size = np.abs(arr.coef)
    out = np.zeros(arr.d)
    for k in range(arr.d):
        harmonics = np.take(size, [3, 4], axis=1 + k).reshape(size.shape[0], -1).sum(axis=1)
        out[k] = np.linalg.norm(harmonics)
    return out


def stack(arrays: list[TrigArray]) -> TrigArray:
    """The entries of several arrays (same joints) one after the other."""
    first = arrays[0]
    return TrigArray(
        first.n,
        first.active,
        np.concatenate([a.degrees for a in arrays]),
        np.concatenate([a.coef for a in arrays]),
        np.concatenate([a.coef_err for a in arrays]),
    )


def combine(arr: TrigArray, parts: list[tuple[float, np.ndarray]]) -> TrigArray:
    """Entries Σ_t w_t · arr[index_t] (weights powers of two: exact products).

    Error: Σ|w_t| error_t plus the sum's rounding, ≤ T·ε·Σ_t |w_t a_t| per coefficient.
    """
    coef = sum(w * arr.coef[idx] for w, idx in parts)
    size = sum(abs(w) * np.abs(arr.coef[idx]) for w, idx in parts)
    assert isinstance(coef, np.ndarray) and isinstance(size, np.ndarray)
    e = coef.shape[0]
    rounding = len(parts) * _EPS * size.reshape(e, -1).sum(axis=1)
    err = sum(abs(w) * arr.coef_err[idx] for w, idx in parts) + rounding
    degrees = np.max([arr.degrees[idx] for _, idx in parts], axis=0)
    return TrigArray(arr.n, arr.active, degrees, coef, np.asarray(err) * (1 + 1e-10))


@dataclass
class TrigTensor:
    """A constant's array (entries in C order of ``shape``) and its flattenings."""

    name: str
    array: TrigArray
    shape: tuple[int, ...]

    @property
    def flattenings(self) -> tuple[tuple[int, ...], ...]:
        return ((0,),) if len(self.shape) == 2 else all_flattenings(len(self.shape))


def mass_tensors(trig: TrigMass) -> dict[str, TrigTensor]:
    """αM's D, c1's C and c2's ∂C in the axis order of ``constants.matrix_objectives``.

    D[k, i, j] = ∂_k M_ij; αM's array there is T[j, k, i] = ∂_k M_ij (M symmetric), c1's
    T[k, i, j] = C(q, e_k)_ij (5), c2's T[k, l, i, j] = ∂_l C(q, e_k)_ij (7).
    """
    n = trig.n
    m = trig.matrix()
    d = stack([derivative(m, k) for k in range(n)])  # entry k·n² + i·n + j
    k, i, j = np.indices((n, n, n)).reshape(3, -1)

    def at(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (a * n + b) * n + c

    alpha = d.take(at(i, j, k))  # T[k', i', j'] = ∂_i' M_j'k' (the indices renamed)
    c = combine(d, [(0.5, at(k, i, j)), (0.5, at(j, i, k)), (-0.5, at(i, k, j))])
    dc = stack([derivative(c, ell) for ell in range(n)])  # entry l·n³ + (k, i, j)
    kk, ll, ij = np.indices((n, n, n * n)).reshape(3, -1)
    c2 = dc.take(ll * n**3 + kk * n * n + ij)
    return {
        "alpha_M": TrigTensor("alpha_M", alpha, (n, n, n)),
        "c1": TrigTensor("c1", c, (n, n, n)),
        "c2": TrigTensor("c2", c2, (n, n, n, n)),
    }


def gravity_tensor(g: TrigArray) -> TrigTensor:
    """cg's array ∂_k g_i as the matrix T[i, k] (8), from g's coefficients."""
    n = g.n
    dg = stack([derivative(g, k) for k in range(n)])  # entry k·n + i
    i, k = np.indices((n, n)).reshape(2, -1)
    return TrigTensor("c_g", dg.take(k * n + i), (n, n))


class _Enclosure:
    """The bound of the module docstring on a batch of boxes (active coordinates (d, B)).

    ``rtol``: the search's, for which boxes get a certificate (step 4 of the module
    docstring; ``certificates``: whether any do, by default for :data:`CERTIFIED`). The
    level and the grouping are fixed here, before the search, so that each box's bound
    depends on that box alone (the searches' boxes may be evaluated elsewhere:
    :mod:`.distributed`).
    """

    def __init__(
        self, tensor: TrigTensor, *, rtol: float = 0.0, certificates: bool | None = None
    ) -> None:
        self.t = tensor
        self.harmonic2 = second_harmonics(tensor.array)
        self.round = tensor.array.round_entries()
        e = self.round.size
        self.chunk = max(1, _CELLS // (3**tensor.array.d * e))
        self.rtol = rtol
        self.level = 0.0
        self.grouping: Grouping | None = None
        self.cells: OrderedDict[tuple[int, ...], np.ndarray] = OrderedDict()
        if certificates is None:
            certificates = tensor.name in CERTIFIED
        if certificates and len(tensor.shape) >= 3:
            self.level, self.grouping = self._prepare()

    def _prepare(self) -> tuple[float, Grouping | None]:
        """A value the norm reaches (power iteration at random q, seeded: the same in every
        process) and the grouping whose certificate is least at the sample where that
        value is reached (the region the search ends in)."""
        arr, shape = self.t.array, self.t.shape
        rng = np.random.default_rng(0)
        q = rng.uniform(-math.pi, math.pi, (arr.d, LEVEL_SAMPLES if arr.d else 1))
        values = arr.values(q).reshape(-1, *shape)
        reached = lower_value(values, "norm")
        top = int(np.argmax(reached))
        return float(reached[top]), best_grouping(values[top])

    def __call__(
        self, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        parts = [
            self._chunk(lo[:, s : s + self.chunk], hi[:, s : s + self.chunk])
            for s in range(0, lo.shape[1], self.chunk)
        ]
        upper, reached, pointwise, split = (np.concatenate(p) for p in zip(*parts, strict=True))
        return upper, reached, pointwise, split

    def _chunk(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        t, shape = self.t, self.t.shape
        d, b = t.array.d, lo.shape[1]
        # the distinct entries expanded and carried to the corners, then gathered
        terms, rem, arcs = t.array.expand_entries(lo, hi, distinct=True)
        verts, round_v = vertex_values(terms, arcs)
        inv = t.array.inverse
        verts = verts[:, :, inv]
        centre = terms[:, 0, inv].reshape(b, *shape)
        e_t = (rem + round_v)[:, inv].reshape(b, *shape)
        # the flattening least at the centre carries the box (any flattening is valid)
        pointwise, choice = least_flattening("norm", centre, t.flattenings)
        upper = chosen_flattening_bound(
            "norm", verts.reshape(b, verts.shape[1], *shape), e_t, choice, t.flattenings
        )
        # the centre's own rounding bound is the same for every box
        reached = reached_at(
            centre, np.broadcast_to(self.round.reshape(shape), centre.shape), "norm"
        )
        if self.grouping is not None:
            vshape = verts.reshape(b, verts.shape[1], *shape)
            q_centre = 0.5 * (lo + hi)
            upper, pointwise = self._certified(
                vshape, e_t, centre, upper, pointwise, reached, q_centre
            )
        # split where the box's bound moves most: the first-order terms (the corners'
        # spread) and the remainder's share of each axis (an axis left wide keeps it)
        r = 0.5 * (hi - lo)
        s_terms = terms[:, [3 ** (d - 1 - k) for k in range(d)]][:, :, inv]
        u_terms = terms[:, [2 * 3 ** (d - 1 - k) for k in range(d)]][:, :, inv]
        s_max, u_max = arcs[:, :, 1, 1], arcs[:, :, 0, 2]
        spread = (
            np.linalg.norm(s_terms, axis=2) * s_max
            + np.linalg.norm(u_terms, axis=2) * u_max
            + self.harmonic2 * 2 * (s_max * u_max + u_max * u_max)
        )
        split = np.argmax(spread + 1e-12 * r.T, axis=1)
        return upper, reached, pointwise, split

    def _certified(
        self,
        verts: np.ndarray,
        e_t: np.ndarray,
        centre: np.ndarray,
        upper: np.ndarray,
        flat: np.ndarray,
        reached: np.ndarray,
        q_centre: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step 4 of the module docstring: the boxes' bounds and pointwise values with a
        certificate made at the centre, where the flattening's looseness there is what
        keeps the bound above the level (the boxes' spread shrinks by splitting, the
        looseness does not)."""
        assert self.grouping is not None
        upper, point = upper.copy(), flat.copy()
        loose = flat > reached * (1 + 0.25 * self.rtol)
        excess = flat - reached
        need = (upper > self.level * (1 + self.rtol)) & loose & (upper - flat < excess)
        idx = np.nonzero(need)[0]
        if idx.size:
            s = self._pool(q_centre[:, idx])
            at_centre = self.grouping.values(self.grouping.matrix(centre[idx]), s)
            bound = certificate_bound(verts[idx], e_t[idx], s, self.grouping)
            upper[idx] = np.minimum(upper[idx], bound)
            point[idx] = np.minimum(flat[idx], at_centre)
        # a loose flattening without a certificate is no value to converge to: the value
        # reached there is (the certificates' are within a fraction of a per cent of it)
        return upper, np.where(loose & ~need, reached, point)

    def _pool(self, q: np.ndarray) -> np.ndarray:
        """The certificates of the cells (:data:`CELL`) holding the points q (d, B): each
        made at its cell's centre when first asked for (a function of the cell alone, so
        the bounds do not depend on the order the boxes come in), kept up to :data:`POOL`."""
        assert self.grouping is not None
        cells = np.floor((q + math.pi) / CELL).astype(np.int64)
        keys = [tuple(col) for col in cells.T.tolist()]
        new = sorted({k for k in keys if k not in self.cells})
        if new:
            index = np.array(new, dtype=float).T.reshape(q.shape[0], len(new))
            at = -math.pi + (index + 0.5) * CELL
            arrays = self.t.array.values(at).reshape(-1, *self.t.shape)
            made, _ = certify_points(arrays, self.grouping)
            for k, s in zip(new, made, strict=True):
                self.cells[k] = s
        out = np.stack([self.cells[k] for k in keys])
        for k in keys:
            self.cells.move_to_end(k)
        while len(self.cells) > POOL:
            self.cells.popitem(last=False)
        return out

    def everywhere(self) -> float:
        """A bound of the tensor's spectral norm valid for every q (:func:`.branch_bound.search`
        uses it for the starting boxes a stopped search never evaluated): finite, loose.

        Each basis function is a product of 1, cos, sin, cos 2·, sin 2· (|·| ≤ 1), so
        |T_i(q)| ≤ Σ_α |a_α| + coef_err for every q (the computed coefficients and their
        error, :class:`.TrigArray`; the sum rounded up), and ‖T(q)‖_σ ≤ ‖flat T(q)‖₂ ≤
        ‖flat E‖₂ for that entrywise bound E (:func:`.tensor_norm.remainder_norm`, the least
        flattening).
        """
        arr = self.t.array
        coef = np.abs(arr.coef).reshape(arr.coef.shape[0], -1)
        grow = 1 + 2 * (coef.shape[1] + 1) * _EPS  # the sums' rounding (terms ≥ 0)
        entries = ((coef.sum(axis=1) + arr.coef_err) * grow).reshape(1, *self.t.shape)
        return float(remainder_norm(entries)[0])


@dataclass
class _Box:
    """The search's starting boxes over the active joints (what ``search`` reads)."""

    name: str
    lower: np.ndarray
    upper: np.ndarray
    active: np.ndarray


def certify_tensor(
    tensor: TrigTensor,
    *,
    rtol: float,
    budget: int,
    deadline: float | None = None,
    progress: Callable[[str], None] | None = None,
    batch: int = 256,
) -> MatrixBoundResult:
    """sup over q of the tensor's spectral norm, certified (module docstring).

    Returned in the q-box method's form (:class:`.MatrixBoundResult`): ``pointwise`` the best
    value of the method at a box centre (step 4 of the module docstring), ``attained`` a
    value the norm takes there, ``argmax`` the full q of that centre (the inactive joints
    at 0).
    """
    arr = tensor.array
    d = arr.d
    if d == 0:  # a constant array: its value is the bound (plus the rounding)
        lo, hi = np.zeros((0, 1)), np.zeros((0, 1))
        upper, reached, pointwise, _ = _Enclosure(tensor, rtol=rtol)(lo, hi)
        return MatrixBoundResult(
            float(upper[0]), float(pointwise[0]), float(reached[0]), np.zeros(arr.n), 1, True
        )
    starts = (-math.pi, -math.pi / 3, math.pi / 3)
    corners = np.array(list(itertools.product(starts, repeat=d))).T.reshape(d, -1)
    box = _Box(tensor.name, corners, corners + 2 * math.pi / 3, np.ones(d, dtype=bool))
    options: dict[str, Any] = {"budget": budget, "deadline": deadline, "progress": progress}
    res = search(_Enclosure(tensor, rtol=rtol), box, rtol=rtol, batch=batch, **options)
    where = np.zeros(arr.n)
    where[arr.active] = res.argmax
    return MatrixBoundResult(
        upper=res.upper,
        pointwise=res.target,
        attained=res.proven,
        argmax=where,
        boxes=res.boxes,
        converged=res.converged,
    )
