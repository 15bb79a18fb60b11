"""Branch and bound for a certified sup of a scalar CasADi expression over a box.

``maximize(objective)`` returns an upper bound that holds for every point of the box (the
largest enclosure over the boxes still alive) and the best value attained at a point. Each
box is bounded by the better of two enclosures, both from :class:`IntervalFunction`:

- the natural one, f(B), and
- the centred (mean-value) form f(c) + Σ_i ∂_i f(B)·(B_i − c_i), whose overestimate shrinks
  with the square of the box width, so boxes near a smooth maximum need not become tiny.

Boxes whose upper bound falls below the best attained value are dropped; the others are
bisected along the coordinate with the largest term of the centred form (a child keeps its
parent's bound where its own is larger, so the bound over the boxes alive never rises).
The loop stops when
(upper − attained) ≤ rtol·|attained| + atol, or when the evaluation budget is spent (the
upper bound then still holds, only the gap is wider: it is reported, never hidden).

Each sweep of the loop evaluates its children with one call of the enclosure, or with a
few where a deadline is set (:class:`_Pace`: sized from the cost of the calls before, so
a search stops close to its deadline, its starting boxes evaluated in pieces too; a box it
never evaluated keeps a bound valid on it, so the result still holds everywhere); a block
under :func:`evaluated_by` hands those calls to another evaluator (``vatc verify --workers``:
:mod:`.distributed` spreads the columns over Dask workers). The loop and the boxes it
evaluates are the same either way, so are the bounds. ``progress`` gets a live line per
sweep: the boxes evaluated and alive, the bound and the attained value in the constant's
own form (:data:`.constant_table.SPECS`: the root of a squared norm, λm's sign) and the gap.
"""

from __future__ import annotations

import contextlib
import functools
import math
import time
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, Protocol

import casadi as ca
import numpy as np

from vatc.interrupts import checkpoint
from vatc.verification.constant_table import DEFAULT_BOXES, SPECS
from vatc.verification.intervals import IntervalFunction, point

RTOL = 1e-3  # default relative tolerance of the branch and bound
ATOL = 1e-9
TIME_PIECES = 128  # starting boxes of a search over the trajectory's time (maximize)


@dataclass
class Objective:
    """A scalar expression f(x, p) over a box of x, with fixed parameter values p."""

    name: str
    x: ca.SX  # the box variables
    expr: ca.SX  # scalar
    p: ca.SX  # parameters
    p_value: np.ndarray
    lower: np.ndarray  # box
    upper: np.ndarray
    #: its values are the squared norms of the constants that the table says are squared
    squared: ClassVar[bool] = True

    def __post_init__(self) -> None:
        self.value_fn = ca.Function(f"{self.name}_f", [self.x, self.p], [self.expr])
        # coordinates the expression depends on: the others are fixed at the box centre
        self.active = np.array(
            [ca.depends_on(self.expr, self.x[i]) for i in range(self.x.numel())], dtype=bool
        ) & (np.asarray(self.upper) > np.asarray(self.lower))

    @cached_property
    def _value_iv(self) -> IntervalFunction:
        return IntervalFunction(self.value_fn)

    @cached_property
    def _full_iv(self) -> IntervalFunction:
        grad = ca.gradient(self.expr, self.x)
        return IntervalFunction(ca.Function(f"{self.name}_fg", [self.x, self.p], [self.expr, grad]))

    def value_at(self, x: np.ndarray) -> float:
        """A proven lower bound of f at the point x (interval evaluation, lower end)."""
        ((lo, _),) = self._value_iv(point(np.asarray(x, dtype=float)[:, None]), point(self.p_value))
        return float(lo[0, 0])

    def fix(self, index: int, value: float) -> None:
        """Hold coordinate ``index`` at ``value`` (a symmetry makes it irrelevant)."""
        self.lower = np.array(self.lower, dtype=float)
        self.upper = np.array(self.upper, dtype=float)
        self.lower[index] = self.upper[index] = value
        self.active[index] = False

    def enclose(
        self, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Upper bound of f on each box (columns of lo, hi) and a lower bound at its centre.

        Returns (upper, centre_lower, centre_value, split_dim).
        """
        p = point(self.p_value)
        c = 0.5 * (lo + hi)
        c = np.minimum(np.maximum(c, lo), hi)
        ((fc_lo, fc_hi),) = self._value_iv(point(c), p)
        (f_lo, f_hi), (g_lo, g_hi) = self._full_iv((lo, hi), p)
        d_lo, d_hi = lo - c, hi - c  # ≤ 0, ≥ 0
        terms = np.maximum(
            np.maximum(g_lo * d_lo, g_lo * d_hi), np.maximum(g_hi * d_lo, g_hi * d_hi)
        )
        terms = np.where(np.isnan(terms), np.inf, terms)
        terms = np.nextafter(terms, np.inf)
        centred = fc_hi[0].copy()
        for row in terms:  # upward-rounded sum
            centred = np.nextafter(centred + row, np.inf)
        # nan (e.g. inf − inf in an unbounded enclosure) means "no bound": never prune on it
        upper = np.minimum(_nan_to(f_hi[0], np.inf), _nan_to(centred, np.inf))
        fc_lo, fc_hi = _nan_to(fc_lo, -np.inf), _nan_to(fc_hi, np.inf)
        split = np.argmax(np.where(self.active[:, None], terms + (hi - lo) * 1e-300, -1.0), axis=0)
        # the value at the centre in floats (CasADi): the attained estimate; an interval's
        # midpoint is no such value where the enclosure is wide (e.g. at a kink of fmin)
        value = _nan_to(np.array(self.value_fn(c, self.p_value), dtype=float).ravel(), -np.inf)
        return upper, fc_lo[0], value, split


def _nan_to(x: np.ndarray, value: float) -> np.ndarray:
    return np.where(np.isnan(x), value, x)


@dataclass
class BoundResult:
    """Certified upper bound, attained value and where, and what the search cost."""

    upper: float
    attained: float
    argmax: np.ndarray
    gap: float  # upper − attained at termination
    rtol: float
    boxes: int  # boxes evaluated
    converged: bool


@dataclass
class Search:
    """What :func:`search` found: the bound over every box alive, the best values, the cost."""

    upper: float  # ≥ the sup over the whole box
    proven: float  # the best proven lower bound of the sup at a point
    target: float  # the best value the convergence test compares with
    argmax: np.ndarray  # centre of the box with the best target
    boxes: int
    converged: bool
    #: (lower, upper) corners of the alive box with the largest bound (None if none is left)
    top_box: tuple[np.ndarray, np.ndarray] | None = None


Enclose = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


class Evaluator(Protocol):
    """Evaluates a search's enclosure elsewhere: ``session(enclose, box)`` is a block in
    which the callable it yields returns what ``enclose(lo, hi)`` would, column for column."""

    def session(
        self, enclose: Enclose, box: Any
    ) -> contextlib.AbstractContextManager[Enclose]: ...  # pragma: no cover - a protocol


#: the evaluator of the searches in this context (None: the enclosure itself, serially)
_EVALUATOR: ContextVar[Evaluator | None] = ContextVar("vatc_box_evaluator", default=None)


@contextlib.contextmanager
def evaluated_by(evaluator: Evaluator) -> Iterator[None]:
    """Every :func:`search` in the block evaluates its boxes with ``evaluator``."""
    token = _EVALUATOR.set(evaluator)
    try:
        yield
    finally:
        _EVALUATOR.reset(token)


def active_evaluator() -> Evaluator | None:
    """The evaluator of the enclosing :func:`evaluated_by` block, None outside one (verified
    PD's loop hands its sweeps to it too)."""
    return _EVALUATOR.get()


def search(
    enclose: Enclose,
    box: Objective | Any,
    *,
    rtol: float,
    atol: float = ATOL,
    budget: int = DEFAULT_BOXES["exact"],
    deadline: float | None = None,
    batch: int = 4096,
    progress: Callable[[str], None] | None = None,
) -> Search:
    """The one branch-and-bound loop of vatc (the exact search and the q-box method).

    ``box``: anything with ``lower``, ``upper``, ``active`` and ``name`` (an
    :class:`Objective` or a ``MatrixObjective``); ``lower``, ``upper`` are one box's
    corners (vectors) or several starting boxes' (one column each). ``enclose(lo, hi)`` →
    (upper bound, proven value, target value, split coordinate) per box (columns). Boxes
    whose bound is below the best proven value are dropped; the boxes with the largest
    bounds are bisected, ``batch`` at a time; converged when the largest bound is within
    rtol·|best target| + atol of the best target; stopped, not converged, at ``budget``
    boxes or at ``deadline`` (time.monotonic()), checked between two calls of the
    enclosure (:class:`_Pace`: the starting boxes are evaluated in pieces too). The bound
    holds either way: starting boxes never evaluated are bounded by
    ``enclose.everywhere()`` where the enclosure has that hook (a bound valid at every
    point of the domain), else by +inf (the constant is then not usable, never wrong).
    Inside :func:`evaluated_by` the enclosures are computed by that evaluator.
    """
    run = functools.partial(
        _loop,
        box=box,
        rtol=rtol,
        atol=atol,
        budget=budget,
        deadline=deadline,
        batch=batch,
        progress=progress,
        everywhere=getattr(enclose, "everywhere", None),
    )
    evaluator = _EVALUATOR.get()
    if evaluator is None:
        return run(enclose)
    with evaluator.session(enclose, box) as evaluate:
        return run(evaluate)


def _loop(
    enclose: Enclose,
    box: Objective | Any,
    *,
    rtol: float,
    atol: float,
    budget: int,
    deadline: float | None,
    batch: int,
    progress: Callable[[str], None] | None,
    everywhere: Callable[[], float] | None = None,
) -> Search:
    """The loop of :func:`search`.

    Every call of the enclosure is one piece of :class:`_Pace` (the starting boxes too), the
    budget, the deadline and a signal are checked between two pieces. A box not evaluated
    when the search stops keeps a bound valid on it: a child's parent's, a starting box's
    ``everywhere()`` (+inf without the hook), so the returned bound holds for every point.
    """
    lo, hi = _start_boxes(box.lower), _start_boxes(box.upper)
    mid = 0.5 * (lo + hi)
    off = ~box.active
    lo[off], hi[off] = mid[off], mid[off]  # f does not depend on them
    pace = _Pace(budget, deadline, batch)
    (ub, proven, target, split), done = pace.evaluate(enclose, [(lo, hi)], first=True)
    evaluated, stopped = done, done < lo.shape[1]
    first = int(np.argmax(target))
    best, best_proven = float(target[first]), float(np.max(proven))
    argmax = 0.5 * (lo[:, first] + hi[:, first])
    # the bound valid everywhere holds on each starting box too: no box's bound exceeds it
    # (the trig q-box corners of a wide box can be looser), and the boxes never evaluated
    # get it (+inf without the hook)
    cover = math.inf if everywhere is None else everywhere()
    ub = np.minimum(ub, cover)
    if stopped:
        rest = np.full(lo.shape[1] - done, cover)
        ub = np.concatenate([ub, rest])
        split = np.concatenate([split, np.zeros(rest.size, dtype=split.dtype)])
    converged = False
    while not stopped:
        checkpoint()
        keep = ub >= best_proven
        lo, hi, ub, split = lo[:, keep], hi[:, keep], ub[keep], split[keep]
        top = float(np.max(ub)) if ub.size else best_proven
        if top - best <= rtol * abs(best) + atol:
            converged = True
            break
        if pace.spent(evaluated):
            break
        order = np.argsort(-ub)
        chosen, rest = order[:batch], order[batch:]
        clo, chi, cdim = lo[:, chosen], hi[:, chosen], split[chosen]
        cols = np.arange(chosen.size)
        cut = 0.5 * (clo[cdim, cols] + chi[cdim, cols])
        left_hi, right_lo = chi.copy(), clo.copy()
        left_hi[cdim, cols] = cut
        right_lo[cdim, cols] = cut
        # the children of the first ``done`` parents, left ones then right ones
        (nub, nproven, ntarget, nsplit), done = pace.evaluate(
            enclose, [(clo, left_hi), (right_lo, chi)], evaluated
        )
        if done < chosen.size:  # stopped inside the sweep: the others stay as they are
            stopped = True
            if done == 0:
                break
            rest = np.concatenate([chosen[done:], rest])
            chosen, clo, chi = chosen[:done], clo[:, :done], chi[:, :done]
            left_hi, right_lo = left_hi[:, :done], right_lo[:, :done]
        nlo = np.concatenate([clo, right_lo], axis=1)
        nhi = np.concatenate([left_hi, chi], axis=1)
        # a child lies in its parent: the parent's bound holds for it too (enclosures such
        # as the cone bound's tangent plane are not monotone, and the bound must not rise)
        nub = np.minimum(nub, np.concatenate([ub[chosen], ub[chosen]]))
        evaluated += nlo.shape[1]
        k = int(np.argmax(ntarget))
        if ntarget[k] > best:
            best = float(ntarget[k])
            argmax = 0.5 * (nlo[:, k] + nhi[:, k])
        best_proven = max(best_proven, float(np.max(nproven)))
        lo = np.concatenate([lo[:, rest], nlo], axis=1)
        hi = np.concatenate([hi[:, rest], nhi], axis=1)
        ub = np.concatenate([ub[rest], nub])
        split = np.concatenate([split[rest], nsplit])
        if progress is not None:
            bound = float(np.max(ub)) if ub.size else best_proven
            progress(progress_line(box, evaluated, ub.size, bound, max(best, best_proven)))
    top = float(np.max(ub)) if ub.size else best_proven
    j = int(np.argmax(ub)) if ub.size else -1
    return Search(
        upper=max(top, best_proven),
        proven=best_proven,
        target=best,
        argmax=argmax,
        boxes=evaluated,
        converged=converged,
        top_box=(lo[:, j].copy(), hi[:, j].copy()) if j >= 0 else None,
    )


FIRST_PIECE = 4  # columns of a time-limited search's first call (its cost is unknown: a
# Panda c2 box costs 0.3-1.4 s, an exact-search box microseconds)
GROWTH = 4  # a time-limited search's call has at most this many times the last one's columns


class _Pace:
    """How many boxes each call of the enclosure gets, and when a search stops.

    A call gets at most 2·``batch`` columns (one sweep's children) and no more than the
    budget has left. With a deadline the first call is small (:data:`FIRST_PIECE`), each
    next one at most :data:`GROWTH` times the last, and no more than the calls so far
    predict to finish by the deadline: cost = fixed + marginal·columns (fixed: the quickest
    call, an interval evaluation's per-call overhead; marginal: the widest call's columns
    beyond it; proportional while one size was seen). A call predicted to end past the deadline
    is not started, so a search ends within about one call's misprediction of its deadline
    instead of one sweep's (Panda's 729 starting c2 boxes were one call of 249 s). The
    pieces partition the columns, so the bounds are those of one call; only where a search
    stops moves.
    """

    def __init__(self, budget: int, deadline: float | None, batch: int) -> None:
        self.budget, self.deadline = budget, deadline
        self.cap = 2 * max(1, batch)
        self.size = self.cap if deadline is None else min(self.cap, FIRST_PIECE)
        self.calls: list[tuple[int, float]] = []  # (columns, seconds) of the calls so far

    def spent(self, evaluated: int) -> bool:
        """The budget is used up or the deadline has passed."""
        late = self.deadline is not None and time.monotonic() > self.deadline
        return evaluated >= self.budget or late

    def _cost(self) -> tuple[float, float]:
        """(fixed, marginal) seconds of a call of the enclosure, from the calls so far."""
        fixed = min(t for _, t in self.calls)
        if len({c for c, _ in self.calls}) < 2:
            return 0.0, max(t / c for c, t in self.calls)
        widest, seconds = max(self.calls)  # the most columns: the least noisy per column
        return fixed, max(seconds - fixed, 0.0) / widest

    def _units(self, units: int, width: int, evaluated: int) -> int:
        """Units (of ``width`` columns each) for the next call, ≤ ``units``; 0: do not start
        one (predicted to end past the deadline)."""
        n = min(units, max(1, self.size // width), -(-(self.budget - evaluated) // width))
        n = max(1, n)
        if self.deadline is not None and self.calls:
            fixed, marginal = self._cost()
            left = self.deadline - time.monotonic() - fixed
            if marginal > 0:
                n = min(n, max(int(left / (marginal * width)), 0))
            elif left < 0:
                n = 0
        return n

    def evaluate(
        self,
        enclose: Enclose,
        parts: list[tuple[np.ndarray, np.ndarray]],
        evaluated: int = 0,
        *,
        first: bool = False,
    ) -> tuple[tuple[np.ndarray, ...], int]:
        """``enclose`` on the boxes of ``parts`` ((lo, hi), as many columns each), piece by
        piece; unit j is column j of every part, results part after part as one call of
        all would return them. Returns them and the units evaluated: all but where the
        budget or the deadline stopped it (checked between pieces); ``first``: at least
        one (a search's starting boxes: an attained value to report)."""
        total, width = parts[0][0].shape[1], len(parts)
        pieces: list[tuple[np.ndarray, ...]] = []
        done = 0
        while done < total and not ((pieces or not first) and self.spent(evaluated)):
            if pieces:
                checkpoint()
            n = self._units(total - done, width, evaluated)
            if n == 0 and (pieces or not first):
                break
            n = max(n, 1)
            cols = slice(done, done + n)
            start = time.monotonic()
            lo = np.concatenate([p[0][:, cols] for p in parts], axis=1)
            hi = np.concatenate([p[1][:, cols] for p in parts], axis=1)
            pieces.append(tuple(np.asarray(a) for a in enclose(lo, hi)))
            self.calls.append((n * width, time.monotonic() - start))
            if self.deadline is not None:
                self.size = min(self.cap, GROWTH * n * width)
            done += n
            evaluated += n * width
        sizes = [p[0].size // width for p in pieces]
        out = tuple(
            np.concatenate(
                [
                    piece[a][k * s : (k + 1) * s]
                    for k in range(width)
                    for piece, s in zip(pieces, sizes, strict=True)
                ]
            )
            if pieces
            else np.zeros(0)
            for a in range(4)
        )
        return out, done


def progress_line(box: Any, boxes: int, alive: int, bound: float, attained: float) -> str:
    """The live line of a search: boxes, the bound and the attained value as the constant's
    (root of a squared norm, λm's sign: :data:`.constant_table.SPECS`), and their gap."""
    spec = SPECS.get(box.name)
    symbol = box.name if spec is None else spec.symbol
    if spec is not None:
        sign = -1.0 if spec.bound == "lower" else 1.0
        root = spec.squared and getattr(box, "squared", False)
        bound, attained = (
            sign * (math.sqrt(max(v, 0.0)) if root else v) for v in (bound, attained)
        )
    gap = abs(bound - attained) / max(abs(attained), 1e-300)
    return (
        f"{symbol}: {boxes} boxes, {alive} alive, bound {bound:.7g}, "
        f"attained {attained:.7g}, gap {100 * gap:.3g} %"
    )


def _start_boxes(bound: np.ndarray) -> np.ndarray:
    """The starting boxes' lower (upper) corners as columns: one box (a vector), or several."""
    bound = np.array(bound, dtype=float)
    return bound[:, None] if bound.ndim == 1 else bound


@dataclass
class _Tiles:
    """An objective's box cut into equal starting boxes along one coordinate (what
    :func:`search` reads of a box)."""

    name: str
    lower: np.ndarray
    upper: np.ndarray
    active: np.ndarray
    squared: bool

    @classmethod
    def of(cls, objective: Objective, pieces: int) -> _Tiles:
        lower, upper = np.array(objective.lower, float), np.array(objective.upper, float)
        lo, hi = np.repeat(lower[:, None], pieces, 1), np.repeat(upper[:, None], pieces, 1)
        axis = np.nonzero(objective.active)[0]
        if axis.size:
            edges = np.linspace(lower[axis[0]], upper[axis[0]], pieces + 1)
            edges[-1] = upper[axis[0]]  # the union is the whole box, to the last float
            lo[axis[0]], hi[axis[0]] = edges[:-1], edges[1:]
        return cls(objective.name, lo, hi, objective.active, objective.squared)


def maximize(
    objective: Objective, *, rtol: float = RTOL, pieces: int = 1, **options: Any
) -> BoundResult:
    """Certified sup of ``objective`` over its box (see the module docstring).

    ``pieces``: start from that many equal boxes along the first active coordinate (for a
    search over t: a call of the enclosure costs about as much for 128 boxes as for one,
    so fewer sweeps to converge, the same bound; the trajectory's sups). ``options``: those
    of :func:`search` (atol, budget, deadline, batch, progress); at the budget or the
    deadline the result is not converged, its bound still holds.
    """
    box = objective if pieces <= 1 else _Tiles.of(objective, pieces)
    res = search(objective.enclose, box, rtol=rtol, **options)
    return BoundResult(
        upper=res.upper,
        attained=res.target,
        argmax=res.argmax,
        gap=res.upper - res.target,
        rtol=rtol,
        boxes=res.boxes,
        converged=res.converged,
    )


def polish(
    objective: Objective, starts: list[np.ndarray], *, exact_hessian: bool = True
) -> tuple[float, np.ndarray | None]:
    """Local maximisation (IPOPT) from ``starts`` inside the box: the best value attained
    (and where; ``None`` if IPOPT failed from every start).

    Each start is one short native solve; a signal that arrives during one stops the loop
    after it (:func:`vatc.interrupts.checkpoint`).
    """
    x, p = objective.x, objective.p
    solver = ca.nlpsol(
        f"{objective.name}_polish",
        "ipopt",
        {"x": x, "f": -ca.substitute(objective.expr, p, ca.DM(objective.p_value))},
        {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.max_iter": 100,
            "ipopt.tol": 1e-12,
            "ipopt.hessian_approximation": "exact" if exact_hessian else "limited-memory",
        },
    )
    best_val, best_x = -np.inf, None
    for x0 in starts:
        checkpoint()
        try:
            sol = solver(
                x0=np.clip(x0, objective.lower, objective.upper),
                lbx=objective.lower,
                ubx=objective.upper,
            )
        except RuntimeError:
            continue
        xs = np.clip(np.array(sol["x"]).ravel(), objective.lower, objective.upper)
        val = float(objective.value_fn(xs, objective.p_value))
        if val > best_val:
            best_val, best_x = val, xs
    return best_val, best_x
