"""λm{M} and λM{M} of (3) for arms whose M(q) is a trigonometric polynomial: ``verified PD``.

Three steps, each rigorous:

1. **M as an exact trigonometric polynomial.** :func:`trig_degrees` walks the instruction
   list of the model's CasADi Function of M and bounds, per entry and joint, the degree in
   (cos q_k, sin q_k): sin/cos of a joint angle have degree 1, products add degrees, sums
   take the larger, parameters and constants have degree 0; any other use of q (a division
   by it, a root) makes the method inapplicable. A serial revolute chain's CRBA has degree
   ≤ 2 in each joint. With degree ≤ 2, M_ij(q) = Σ_α a_α Π_k b_{α_k}(q_k) with b ∈ {1, cos,
   sin, cos 2·, sin 2·}, and five equally spaced samples per joint determine the a_α exactly
   (the discrete Fourier transform of a 5^d grid, d the joints M depends on). The samples are
   interval evaluations of the model's own Function; their radii and the transform's
   rounding give a bound ``coef_err`` of every coefficient's error.
2. **Expansion on a box** c ± r. With q_k = c_k + δ_k, s = sin δ, u = 1 − cos δ, every basis
   function of q_k is an exact combination of {1, s, u, su, u²} (cos 2δ = 1 − 4u + 2u²,
   sin 2δ = 2s − 2su), so M(c + δ) = Σ_β A_β Π_k φ_(β_k) + R with φ ∈ {1, s, u} (the part
   affine in (s_k, u_k) on each axis, kept exactly) and R the terms with su or u² on some
   axis (order ≥ 3), bounded entrywise by |a_β| times the sup of each factor (|s| ≤ sin r,
   0 ≤ u ≤ 1 − cos r): no interval dependency. Entries are grouped by their degree per
   joint: each group is expanded over its own joints only, with 3 harmonics where its degree
   is 1 (the coefficients the degree walk proves 0 are 0).
3. **Verified positive definiteness** (Rump). (s_k, u_k) stays on an arc, held by the triangle
   of the arc's ends and the tangents' meeting point (:func:`_arc_triangle`). λmin is
   concave and λmax convex in the matrix, and the kept part is affine in (s_k, u_k) for each
   k, so M(q) − λI (λm) or λI − M(q) (λM) is positive definite on the whole box if K + R is
   for every corner matrix K of the product of triangles (3^d) and every |R| ≤ e. For each
   corner: L = chol(K) in floating point, G = L⁻¹ (triangular, nonsingular), and
   G(K + R)Gᵀ = I + (GKGᵀ − I) + GRGᵀ is positive definite when
   ‖GKGᵀ − I‖_F + γ‖|G||K||G|ᵀ‖_F + ‖|G| e |G|ᵀ‖₂ < 1 (the middle term the rounding of the
   product). The congruence by G is the scaling: a wrist's 0.016 kg·m² and a shoulder's 4.7
   are compared in the metric of M − λI itself.

Before the corners, :func:`box_test` tries cheaper sufficient tests in the metric of the
centre's σM(c) − λI (one eigendecomposition a box): Gershgorin's discs over the whole box
(the affine part's spread bounded entrywise), then at each corner; Rump's test runs only at
the corners left, each box's weakest first (a box fails at its first failing corner), and a
box whose corners' Rayleigh quotients already fail is split at once.

A branch and bound (:func:`certify_eigenvalue`) runs over boxes of the joints M depends on
(4^d boxes of radius π/4 to start, so that r < π/2 for the triangle), depth first in sweeps
of :data:`SWEEP` boxes (on Dask workers under ``vatc verify``'s pool, :mod:`.distributed`,
with the serial result): the target λ of a sweep is (1 ∓ rtol) times the best eigenvalue
at a box centre before it, rtol at least
:data:`.constant_table.PD_RTOL_FLOOR` (:func:`pd_rtol`); a box that fails is bisected along
the coordinate whose s and u terms move I + Y most in the centre's metric (so along the
joints that move the eigenvalue under test: the UR5's λmin mostly q5, not all of M); λ is
the certified bound once every box has passed (a box passed at λ also passes any λ further
from the spectrum). At the budget, each box left keeps Weyl's bound from its parent's
corners and remainder (computed when the parent was split: stopping costs no further
expansion), still valid.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from vatc.interrupts import checkpoint
from vatc.verification.branch_bound import Enclose, active_evaluator
from vatc.verification.constant_table import PD_RTOL_FLOOR
from vatc.verification.matrix_bounds import MatrixBoundResult
from vatc.verification.tensor_norm import norm_bound, rounding_margin
from vatc.verification.trig_polynomial import TrigMass, basis_weights, vertex_matrices

_EPS = np.finfo(float).eps
METHOD = "verified PD"
TIME_SHARE = 2.0  # fair shares of a time budget per search (compute_constants): the dearest
#: boxes per sweep of :func:`certify_eigenvalue` (one target each; on Dask workers one task
#: per worker): a UR5 box costs about 0.5 ms of CPU, a Panda box 2.5–3 ms
SWEEP = 2048


def pd_rtol(rtol: float) -> float:
    """The relative tolerance verified PD certifies at for a requested ``rtol``: at least
    :data:`.constant_table.PD_RTOL_FLOOR`. λmin of a URDF arm is flat (the UR5's within 5 %
    of its minimum on 60 % of q-space), so the boxes a test at (1 − rtol)·λm needs grow
    fast as rtol shrinks."""
    return max(float(rtol), PD_RTOL_FLOOR)


def passes(k: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Whether K + R is positive definite for every symmetric |R| ≤ e (step 3), per matrix.

    k (N, n, n) symmetric, e (N, n, n) ≥ 0. Rump's test with G = chol(K)⁻¹ (module docstring).
    """
    n = k.shape[-1]
    ell, ok = _cholesky(k)
    ell[~ok] = np.eye(n)
    g = _lower_inverse(ell)
    y = g @ k @ np.swapaxes(g, 1, 2) - np.eye(n)
    ag = np.abs(g)
    # the product's rounding, γ‖|G||K||G|ᵀ‖_F ≤ γ‖G‖_F²‖K‖_F (submultiplicative)
    gam = 2 * (n + 2) * _EPS / (1 - 2 * (n + 2) * _EPS)
    g2 = _squares(g)
    mag = g2 * np.sqrt(_squares(k)) * (1 + 4 * n * _EPS)
    off = np.sqrt(_squares(y)) + gam * mag
    pert = norm_bound(ag @ e @ np.swapaxes(ag, 1, 2)) * (1 + 4 * (n + 2) * _EPS)
    finite = np.isfinite(g2)  # an entry ±∞ or NaN (or one past 1e154: refused too)
    return ok & finite & ((off + pert) * (1 + 4 * _EPS) < 1.0)


def _squares(a: np.ndarray) -> np.ndarray:
    """Σ of the squared entries of each matrix of a stack (N, n, n): ‖a‖_F²."""
    flat = a.reshape(a.shape[0], a.shape[1] * a.shape[2])
    return np.einsum("ij,ij->i", flat, flat)


def box_test(
    terms: np.ndarray,
    e: np.ndarray,
    arcs: np.ndarray,
    sign: float,
    target: float,
    count: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Whether σM(q) − λI ≻ 0 on each box (step 3, λ = ``target``): good (B,), and for the
    boxes that fail the σ·corner matrices (F, 3^d, n, n) and their e (F, n, n) (Weyl's bound).

    Three stages, each sufficient alone, the cheaper first; a box goes on only if it fails.
    All share G ≈ K₀^(-1/2), K₀ = σM(c) − λI the centre's (one eigh a box), and the
    scaled terms T_β = G σA_β Gᵀ, so that X = G(σM − λI + σR)Gᵀ = I + Y₀ + Σ_β φ_β T_β + Z
    with |Z| ≤ N (the remainder and every rounding, conjugated by |G|):

    a. *whole box*: Gershgorin's discs of I + Y₀ with radii grown by Σ_β |T_β| sup|φ_β| (the
       arc's sup: |s| ≤ sin r, 0 ≤ u ≤ 1 − cos r) and N: one test, no corners;
    b. *corners, centre's metric*: Gershgorin at each of the 3^d corners I + Y_v of the
       triangles' product (a contraction of the T_β) with radii grown by N;
    c. *Rump at the corners* that failed b (:func:`passes` on I + Y_v, a Cholesky each):
       first the weakest corner of each box (the least bound of b), then the others of the
       boxes it passed; a box passes iff all its corners do, so the order changes no verdict.

    Before b, a box whose corners' diagonal of I + Y_v (Rayleigh quotients of K_v in the
    centre's eigenvectors) is not positive fails at once: no stage could pass it.

    ``count`` (4,): incremented by the boxes passed at each stage, then those failed early.
    """
    nv, n = terms.shape[1], terms.shape[-1]
    eye = np.eye(n)
    a = sign * terms  # exact (σ = ±1)
    k0 = a[:, 0] - target * eye
    e0 = e + _EPS * (np.abs(a[:, 0]) + abs(target) * eye)  # K₀'s own rounding
    # G = diag(w)^(-1/2) Vᵀ from K₀'s eigenvectors: Gershgorin's discs are tightest in the
    # centre's eigenbasis; any G serves (I + Y + Z ≻ 0 proven for the exact GXGᵀ makes G
    # nonsingular, and X ≻ 0 with it), so LAPACK's G needs no error bound of its own
    w, v = np.linalg.eigh(k0)
    ok = w[:, 0] > 0
    g = np.swapaxes(v, 1, 2) / np.sqrt(np.where(ok[:, None], np.abs(w), 1.0))[:, :, None]
    ok &= np.all(np.isfinite(g), axis=(1, 2))
    g[~ok] = eye
    gt = np.swapaxes(g, 1, 2)
    # T_β = G A_β Gᵀ as two products of (3^d·n, n) by (n, n) a box: A_β Gᵀ, then
    # (A_β Gᵀ)ᵀ = G A_β (A_β symmetric) times Gᵀ; each entry the sum of n² products of
    # G @ A_β @ Gᵀ, in another order: rounded within the γ below
    rows = (a.shape[0], -1, n)
    half = np.swapaxes((a.reshape(rows) @ gt).reshape(a.shape), 2, 3)
    scaled = (half.reshape(rows) @ gt).reshape(a.shape)
    scaled[:, 0] = g @ k0 @ gt - eye  # Y₀ (≈ 0: the rounding of the factor)
    # the products' rounding: γ|G||X||G|ᵀ for every term (2γ for K₀, with the − I)
    gam = 2 * (n + 2) * _EPS / (1 - 2 * (n + 2) * _EPS)
    top = basis_weights(np.abs(arcs).max(axis=2))  # max |φ_β| over the triangles' corners
    abs_a = np.abs(a)
    spread = np.einsum("bt,btij->bij", top[:, 1:], abs_a[:, 1:])
    unscaled = e0 + gam * spread + 2 * gam * np.abs(k0)
    ag = np.abs(g)
    grow = 1 + 4 * (n + 2) * _EPS  # non-negative products and sums: relative rounding
    noise = (ag @ unscaled @ np.swapaxes(ag, 1, 2)) * grow
    # a. the whole box
    sup = basis_weights(
        np.stack([np.ones_like(arcs[:, :, 1, 1]), arcs[:, :, 1, 1], arcs[:, :, 0, 2]], 2)
    )
    reach = np.einsum("bt,btij->bij", sup[:, 1:], np.abs(scaled[:, 1:])) * (1 + 4 * nv * _EPS)
    good = ok & _gershgorin(scaled[:, 0], (noise + reach) * grow)
    if count is not None:
        count[0] += int(good.sum())
    # necessary: the diagonal of I + Y_v (a Rayleigh quotient of K_v, less e's share) > 0
    # at every corner, else no stage can pass the box (a contraction of 3^d·n numbers)
    rest = np.nonzero(ok & ~good)[0]
    if rest.size:
        idx = np.arange(n)
        diag, _ = vertex_matrices(scaled[rest][:, :, idx, idx], arcs[rest])
        hopeful = np.all(1.0 + diag - noise[rest][:, None, idx, idx] > 0, axis=(1, 2))
        ok[rest[~hopeful]] = False
        if count is not None:
            count[3] += int((~hopeful).sum())
        rest = rest[hopeful]
    # b. the corners in the centre's metric; c. Rump at the corners left, on I + Y_v itself
    if rest.size:
        y, round_y = vertex_matrices(scaled[rest], arcs[rest])
        around = (noise[rest] + round_y) * grow  # |Z| at every corner of the box
        lower = _gershgorin_lower(y, around[:, None])
        corner_ok = lower > 0
        passed_b = np.asarray(corner_ok.all(axis=1))
        good[rest[passed_b]] = True

        def rump(box: np.ndarray, corner: np.ndarray) -> None:
            k = y[box, corner] + eye
            corner_ok[box, corner] = passes(k, around[box] + _EPS * np.abs(k))  # k's rounding

        # each box's weakest corner first (the least Gershgorin bound): a box fails at its
        # first corner that fails, so the others are tested only in the boxes it leaves
        todo = ~corner_ok
        weakest = np.argmin(lower, axis=1)
        first = np.nonzero(~passed_b)[0]
        rump(first, weakest[first])
        todo[first, weakest[first]] = False
        todo[~corner_ok[np.arange(rest.size), weakest]] = False
        rump(*np.nonzero(todo))
        passed_c = corner_ok.all(axis=1) & ~passed_b
        good[rest[passed_c]] = True
        if count is not None:
            count[1] += int(passed_b.sum())
            count[2] += int(passed_c.sum())
    fail = np.nonzero(~good)[0]
    if not fail.size:
        return good, np.zeros((0, nv, n, n)), np.zeros((0, n, n)), np.zeros(0, dtype=np.int64)
    # the boxes that fail: their corners for Weyl's bound
    verts, round_v = vertex_matrices(terms[fail], arcs[fail])
    verts = sign * verts
    err = e[fail] + round_v + _EPS * np.abs(verts).max(axis=1)
    # split where the terms move I + Y most: in the centre's metric, so along the joints
    # that move the eigenvalue under test (the UR5's λmin: mostly q5), not all of M
    dims = _split_scaled(scaled[fail], arcs[fail])
    far = ~ok[fail]
    dims[far] = _split(terms[fail[far]], arcs[fail[far]])
    return good, verts, err, dims


def _gershgorin(y: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Whether I + Y + Z ≻ 0 for every |Z| ≤ ``noise`` (Gershgorin's discs), per matrix."""
    return _gershgorin_lower(y, noise) > 0


def _gershgorin_lower(y: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Per matrix, a number that is > 0 only if I + Y + Z ≻ 0 for every |Z| ≤ ``noise``.

    λmin ≥ min_i 1 + Y_ii − Σ_j N_ij − Σ_(j≠i) |Y_ij| (Gershgorin's discs); the sums of
    non-negative terms are rounded up by a relative factor, the last subtraction by a few
    ulp (subtracted here, so the sign decides). Its size orders the corners (weakest first).
    """
    n = y.shape[-1]
    off = np.abs(y)
    idx = np.arange(n)
    off[..., idx, idx] = 0.0
    diag = y[..., idx, idx]
    radius = (off.sum(axis=-1) + noise.sum(axis=-1)) * (1 + 8 * (n + 2) * _EPS)
    lower = 1.0 + diag - radius
    return np.asarray(np.min(lower - 4 * _EPS * (1.0 + np.abs(diag) + radius), axis=-1))


def _cholesky(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky factors of a stack (N, n, n), column by column over the whole stack; ok (N,).

    Any nonsingular factor serves Rump's test (it is checked a posteriori), so a matrix whose
    pivot is not positive only needs flagging (``ok`` False), not an exception per matrix.
    """
    n = k.shape[-1]
    ell = np.zeros_like(k)
    ok = np.ones(k.shape[0], dtype=bool)
    for j in range(n):
        row = ell[:, j, :j]
        pivot = k[:, j, j] - np.einsum("bi,bi->b", row, row)
        ok &= pivot > 0
        diag = np.sqrt(np.where(pivot > 0, pivot, 1.0))
        ell[:, j, j] = diag
        below = k[:, j + 1 :, j] - np.einsum("bri,bi->br", ell[:, j + 1 :, :j], row)
        ell[:, j + 1 :, j] = below / diag[:, None]
    return ell, ok


def _lower_inverse(ell: np.ndarray) -> np.ndarray:
    """L⁻¹ of a stack of lower triangular L (N, n, n), row by row (forward substitution)."""
    n = ell.shape[-1]
    g = np.zeros_like(ell)
    inv_diag = 1.0 / np.diagonal(ell, axis1=1, axis2=2)
    for i in range(n):
        g[:, i, i] = inv_diag[:, i]
        if i:
            row = np.einsum("bk,bkj->bj", ell[:, i, :i], g[:, :i, :i])
            g[:, i, :i] = -row * inv_diag[:, i, None]
    return g


@dataclass
class EigenvalueResult:
    """A certified bound of λmin (``side = "lower"``) or λmax of M over q, and its cost."""

    certified: float
    attained: float
    argmax: np.ndarray  # q at the box centre with the attained eigenvalue
    boxes: int
    converged: bool
    # boxes passed by each stage of :func:`box_test` (whole box, corners by Gershgorin, Rump),
    # then those failed early (a corner's Rayleigh quotient)
    stages: tuple[int, ...] = (0, 0, 0, 0)


def certify_eigenvalue(
    trig: TrigMass,
    side: str,
    *,
    rtol: float,
    budget: int,
    deadline: float | None = None,
    batch: int = 32,  # small stacks stay in cache: about half the time a box of 256
    sweep: int = SWEEP,
    progress: Callable[[str], None] | None = None,
) -> EigenvalueResult:
    """inf λmin(M(q)) (``side="lower"``) or sup λmax(M(q)) (``"upper"``), certified (step 3).

    Depth first in sweeps of ``sweep`` boxes (a sweep's children ahead of the boxes left),
    each sweep tested at one target λ from the best centre value before it (the seed's at
    first), in stacks of ``batch`` (:class:`_BoxTests`). Inside
    :func:`.branch_bound.evaluated_by` (``vatc verify --workers``) the sweeps go to that
    evaluator: on Dask workers once the search has run long (:mod:`.distributed`). A box's
    verdict depends on that box and the target alone, and the loop (the boxes, the targets,
    where it stops at ``budget``) is the same wherever a sweep is evaluated: so are the
    result and the box counts. Why the last target is certified: the targets only move away
    from the spectrum (σλ falls with the best value), and σM − λI ≻ 0 on a box at one λ
    implies it at every smaller σλ, so every box passed at an earlier target passes at the
    last. The budget and the deadline are checked between sweeps (a sweep never passes the
    budget; the deadline by at most one sweep).
    """
    n, d = trig.n, trig.d
    sign = 1.0 if side == "lower" else -1.0  # test σ(M − λI) ≻ 0
    # 4^d boxes of radius π/4 (the arc's triangle needs r < π/2)
    starts = (-math.pi, -0.5 * math.pi, 0.0, 0.5 * math.pi)
    corners = np.array(list(itertools.product(starts, repeat=d))).T.reshape(d, -1)
    lo, hi = corners, corners + 0.5 * math.pi
    best, where = _seed(trig, sign)  # σ·eigenvalue at a point (the smaller the better)
    boxes, left = 0, (lo, hi)
    # a valid bound of each box left: its parent's, or at first the one valid for every q
    floor = np.full(lo.shape[1], _global_floor(trig, sign))
    fallback = math.inf  # the bound of the boxes given up at the budget (σ-form)
    converged = True
    stages = np.zeros(4, dtype=np.int64)
    test = _BoxTests(trig, sign, batch)
    evaluator = active_evaluator()
    session: contextlib.AbstractContextManager[Callable[..., tuple]] = contextlib.nullcontext(test)
    if evaluator is not None:  # it calls the tests as it would an enclosure, with the target
        session = evaluator.session(cast(Enclose, test), trig)
    with session as evaluate:
        while left[0].shape[1]:
            checkpoint()
            lo, hi = left
            size = min(sweep, budget - boxes, lo.shape[1])
            mix = _mixed(size)  # each worker's chunk spread over the sweep: its cost balanced
            blo, bhi, bfloor = lo[:, :size][:, mix], hi[:, :size][:, mix], floor[:size][mix]
            rest, rest_floor = (lo[:, size:], hi[:, size:]), floor[size:]
            target = best - rtol * abs(best)
            centre, good, weyl, dims, count = evaluate(blo, bhi, target)
            boxes += blo.shape[1]
            stages += count.sum(axis=0)
            j = int(np.argmin(centre))
            if centre[j] < best:
                best = float(centre[j])
                where = np.zeros(n)
                where[trig.active] = 0.5 * (blo[:, j] + bhi[:, j])
            bad = np.nonzero(~good)[0]
            # Weyl about the centre: valid for the box and its halves, kept for the budget's end
            weyl = np.maximum(weyl[bad], bfloor[bad])
            if boxes >= budget or (deadline is not None and time.monotonic() > deadline):
                fallback = min(
                    float(np.min(weyl, initial=math.inf)),
                    float(np.min(rest_floor, initial=math.inf)),
                )
                converged = not (bad.size or rest_floor.size)
                break
            if progress is not None:
                progress(
                    f"{side} eigenvalue of M: {boxes} boxes, "
                    f"{rest[0].shape[1] + 2 * bad.size} left, "
                    f"target {sign * target:.6g}, attained {sign * best:.6g}"
                )
            nlo, nhi = _bisect(blo[:, bad], bhi[:, bad], dims[bad])
            # depth first (children ahead of the rest): the frontier stays small
            left = (np.concatenate([nlo, rest[0]], 1), np.concatenate([nhi, rest[1]], 1))
            floor = np.concatenate([weyl, weyl, rest_floor])
    target = best - rtol * abs(best)
    # boxes never expanded keep the global bound (the first 4^d) or their parent's
    certified = target if converged else min(target, fallback)
    return EigenvalueResult(
        certified=sign * certified,
        attained=sign * best,
        argmax=where,
        boxes=boxes,
        converged=converged,
        stages=tuple(int(v) for v in stages),
    )


def _mixed(size: int, stride: int = 32) -> np.ndarray:
    """The order of a sweep's boxes for its tests: every ``stride``-th box, then the next
    residue, and so on. Neighbours in the depth-first stack are siblings of similar cost;
    a contiguous chunk of this order (a worker's share, :mod:`.distributed`) samples the
    whole sweep. The loop uses it wherever the sweep runs, so the results are the same."""
    return np.argsort(np.arange(size) % stride, kind="stable")


@dataclass
class _BoxTests:
    """One sweep's boxes tested at one target (:func:`certify_eigenvalue`; what a Dask worker
    runs). Picklable: the TrigMass and σ go to the workers once per search, the target
    (a float) with each sweep."""

    trig: TrigMass
    sign: float
    batch: int

    def __call__(self, lo: np.ndarray, hi: np.ndarray, target: float) -> tuple[np.ndarray, ...]:
        """Per box (columns of lo, hi), in stacks of ``batch``: σλ at its centre rounded up
        (LAPACK's margin and the expansion's), whether :func:`box_test` passed it at
        ``target``, Weyl's bound about its centre (σ-form; −inf where it passed) and its
        split coordinate; then the boxes per stage of :func:`box_test`, shape (1, 4)."""
        size = lo.shape[1]
        centre = np.empty(size)
        good = np.zeros(size, dtype=bool)
        weyl = np.full(size, -math.inf)
        dims = np.zeros(size, dtype=np.int64)
        count = np.zeros(4, dtype=np.int64)
        # the expansion's rounding at a centre: one matrix, the same for every box
        rounding = norm_bound(self.trig.round_matrix[None])[0]
        for start in range(0, size, self.batch):
            if start:
                checkpoint()
            cols = slice(start, start + self.batch)
            terms, e, arcs = self.trig.expand(lo[:, cols], hi[:, cols])
            a0 = terms[:, 0]
            w = np.linalg.eigvalsh(a0)
            value = self.sign * (w[:, 0] if self.sign > 0 else w[:, -1])
            centre[cols] = value + rounding_margin(a0) + rounding
            passed, verts, err, split = box_test(terms, e, arcs, self.sign, target, count=count)
            fail = np.nonzero(~passed)[0]
            good[cols] = passed
            weyl[start + fail] = _weyl(self.sign * a0[fail], verts, err)
            dims[start + fail] = split
        return centre, good, weyl, dims, count[None]


def _global_floor(trig: TrigMass, sign: float) -> float:
    """A lower bound of σ·eigenvalue(M(q)) valid for every q (finite, loose): the bound of
    boxes never expanded when a search stops.

    Every basis function but the constant moves by at most 2 between two configurations, so
    |M(q) − M(0)| ≤ 2·Σ_(α≠0) |a_α| + the coefficients' and M(0)'s rounding, entrywise
    (step 1); Weyl then bounds the eigenvalue by M(0)'s less that matrix's norm.
    """
    n = trig.n
    coef = np.abs(trig.coef).reshape(trig.coef.shape[0], -1)
    spread = np.zeros((n, n))
    upper = 2 * (coef.sum(axis=1) - coef[:, 0]) * (1 + 4 * coef.shape[1] * _EPS)
    spread[trig.rows, trig.cols] = upper
    spread[trig.cols, trig.rows] = upper
    a0 = trig.at(np.zeros((trig.d, 1)))
    w = np.linalg.eigvalsh(sign * a0)[0, 0] - rounding_margin(a0)[0]
    shift = norm_bound((spread + 2 * trig.round_matrix)[None])[0]
    value = float(w - shift)
    return value - 4 * _EPS * abs(value) - 1e-300  # the subtraction, rounded down


def _weyl(a0: np.ndarray, k: np.ndarray, e: np.ndarray) -> np.ndarray:
    """A lower bound of λmin(K + R), |R| ≤ e, over the corners K (B, V, n, n) of each box: (B,).

    λmin(a0) − max_v ‖K_v − a0‖₂ − ‖e‖₂ (Weyl), a0 the centre term: one eigenvalue problem a
    box instead of one a corner.
    """
    b, nv, n = k.shape[0], k.shape[1], k.shape[2]
    w = np.linalg.eigvalsh(a0)[:, 0] - rounding_margin(a0)
    diff = np.abs(k - a0[:, None]).reshape(b * nv, n, n)
    spread = norm_bound(diff).reshape(b, nv).max(axis=1, initial=0.0)
    spread = spread + 4 * _EPS * norm_bound(np.abs(k).max(axis=1))  # the subtraction's rounding
    return w - spread - norm_bound(e)


def _seed(trig: TrigMass, sign: float, count: int = 4096) -> tuple[float, np.ndarray]:
    """The least σ·eigenvalue of M found (rounded up), and where: ``count`` random
    configurations, then a pattern search from the best eight.

    A value found early sets the target at once: fewer boxes are split for a target the
    attained value would undercut later anyway.
    """

    def value(c: np.ndarray) -> np.ndarray:
        a0 = trig.at(c)
        w = np.linalg.eigvalsh(a0)
        v = sign * (w[:, 0] if sign > 0 else w[:, -1])
        return v + rounding_margin(a0) + norm_bound(np.broadcast_to(trig.round_matrix, a0.shape))

    d = trig.d
    rng = np.random.default_rng(0)
    c = rng.uniform(-math.pi, math.pi, (d, count))
    v = value(c)
    keep = np.argsort(v)[:8]
    c, v = c[:, keep], v[keep]
    moves = np.concatenate([np.eye(d), -np.eye(d)], 1)  # (d, 2d)
    for step in (0.2, 0.1, 0.05, 0.02, 0.01, 0.005):
        for _ in range(20):
            trial = (c[:, :, None] + step * moves[:, None, :]).reshape(d, -1)
            tv = value(trial).reshape(c.shape[1], -1)
            j = np.argmin(tv, axis=1)
            better = tv[np.arange(c.shape[1]), j] < v
            if not better.any():
                break
            c[:, better] = trial.reshape(d, c.shape[1], -1)[:, better, j[better]]
            v[better] = tv[better, j[better]]
    i = int(np.argmin(v))
    where = np.zeros(trig.n)
    where[trig.active] = c[:, i]
    return float(v[i]), where


def _split_scaled(scaled: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """The coordinate whose terms ‖T_s‖·sin r + ‖T_u‖·(u's range on the triangle) are largest,
    T_β = G σA_β Gᵀ in the metric of the centre's σM(c) − λI (:func:`box_test`)."""
    d = arcs.shape[1]
    ds = scaled[:, [3 ** (d - 1 - k) for k in range(d)]]  # β = e_k: s_k
    du = scaled[:, [2 * 3 ** (d - 1 - k) for k in range(d)]]  # β = 2e_k: u_k
    size_s = np.sqrt(np.sum(ds * ds, axis=(2, 3)))
    size_u = np.sqrt(np.sum(du * du, axis=(2, 3)))
    return np.argmax(
        size_s * arcs[:, :, 1, 1] + size_u * (arcs[:, :, 0, 2] - arcs[:, :, 2, 2]), axis=1
    )


def _split(terms: np.ndarray, arcs: np.ndarray) -> np.ndarray:
    """The coordinate whose first-order terms sin r·∂_s M + (1 − cos r)·∂_u M are largest
    in M(c)'s diagonal scaling."""
    d = arcs.shape[1]
    a0 = terms[:, 0]
    ds = terms[:, [3 ** (d - 1 - k) for k in range(d)]]  # β = e_k: s_k
    du = terms[:, [2 * 3 ** (d - 1 - k) for k in range(d)]]  # β = 2e_k: u_k
    scale = 1.0 / np.sqrt(np.maximum(np.abs(np.diagonal(a0, axis1=1, axis2=2)), 1e-300))
    outer = scale[:, None, :, None] * scale[:, None, None, :]

    def size(t: np.ndarray) -> np.ndarray:
        return np.sqrt(np.sum((t * outer) ** 2, axis=(2, 3)))  # (B, d)

    return np.argmax(size(ds) * arcs[:, :, 1, 1] + size(du) * arcs[:, :, 0, 2], axis=1)


def _bisect(lo: np.ndarray, hi: np.ndarray, dim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cols = np.arange(lo.shape[1])
    cut = 0.5 * (lo[dim, cols] + hi[dim, cols])
    left_hi, right_lo = hi.copy(), lo.copy()
    left_hi[dim, cols] = cut
    right_lo[dim, cols] = cut
    return np.concatenate([lo, right_lo], 1), np.concatenate([left_hi, hi], 1)


def as_matrix_result(res: EigenvalueResult, name: str) -> MatrixBoundResult:
    """The result in the q-box method's convention (λm as λmax of −M) for certify_matrix."""
    sign = -1.0 if name == "lambda_m" else 1.0
    return MatrixBoundResult(
        upper=sign * res.certified,
        pointwise=sign * res.attained,
        attained=sign * res.attained,
        argmax=res.argmax,
        boxes=res.boxes,
        converged=res.converged,
    )
