"""Interval arithmetic over CasADi SX Functions: one small interpreter, vectorised over boxes.

Every certified constant of vatc (P2–P4, the trajectory bounds) is an enclosure computed by
running the instruction list of the model's own CasADi Function (``n_instructions``,
``instruction_id``, ``instruction_input``, ``instruction_output``, ``instruction_constant``)
on intervals instead of floats. An interval is a pair of numpy arrays ``(lo, hi)`` of one
shape (one entry per box), so a branch-and-bound sweep evaluates its whole frontier of boxes
in one pass over the instructions.

Rounding. numpy computes in round-to-nearest; every result is widened outwards by one ulp
(``nextafter``), which encloses the exact result of +, −, ×, ÷ and √ (correctly rounded in
IEEE 754). sin, cos, exp and log are not correctly rounded by libm; their results are widened
by 1e-15 absolute (sin, cos: results in [−1, 1]) or 2e-15 relative (exp, log), i.e. by more
than 4 ulp, far above the error of any libm in use. Constants are the doubles CasADi holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

_INF = np.inf
_TWO_PI = 2.0 * math.pi
_TRIG_ABS = 1e-15  # widening of sin/cos results (absolute)
_EXP_REL = 2e-15  # widening of exp/log results (relative)
_PERIOD_SLACK = 1e-12  # slack when testing whether an interval holds an extremum of sin/cos

Interval = tuple[np.ndarray, np.ndarray]
#: One instruction of :class:`IntervalFunction`: (op, out, arg, extra), laid out by op:
#: OP_CONST (slot, None, value), OP_INPUT (slot, (input, nonzero), None), OP_OUTPUT
#: ((output, nonzero), slot, None), a unary op (slot, slot, rule), a binary op (slot,
#: (slot, slot), rule). The layout follows the op code, which mypy cannot see: Any.
_Step = tuple[int, Any, Any, Any]
#: A work slot's linear form L·x in the entries of x (exact rational coefficients).
_Form = tuple[Fraction, ...]


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -_INF)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, _INF)


def add(a: Interval, b: Interval) -> Interval:
    """a + b, outward rounded."""
    return _down(a[0] + b[0]), _up(a[1] + b[1])


def sub(a: Interval, b: Interval) -> Interval:
    """a − b, outward rounded."""
    return _down(a[0] - b[1]), _up(a[1] - b[0])


def neg(a: Interval) -> Interval:
    """−a (exact)."""
    return -a[1], -a[0]


def mul(a: Interval, b: Interval) -> Interval:
    """a · b, outward rounded."""
    p1, p2, p3, p4 = a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]
    lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
    hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    # 0 · inf gives nan: the product of an unbounded interval with one holding 0 is unbounded
    return _down(np.where(np.isnan(lo), -_INF, lo)), _up(np.where(np.isnan(hi), _INF, hi))


def div(a: Interval, b: Interval) -> Interval:
    """a / b, outward rounded; unbounded where b holds 0."""
    zero = (b[0] <= 0) & (b[1] >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p1, p2, p3, p4 = a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1]
        lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
        hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    return _down(np.where(zero, -_INF, lo)), _up(np.where(zero, _INF, hi))


def sq(a: Interval) -> Interval:
    """a², with the dependency handled (never negative)."""
    lo2, hi2 = a[0] * a[0], a[1] * a[1]
    low = np.where(a[0] >= 0, lo2, np.where(a[1] <= 0, hi2, 0.0))
    high = np.where(a[0] >= 0, hi2, np.where(a[1] <= 0, lo2, np.maximum(lo2, hi2)))
    return np.maximum(_down(low), 0.0), _up(high)


def fabs(a: Interval) -> Interval:
    """|a| (exact)."""
    low = np.where(a[0] >= 0, a[0], np.where(a[1] <= 0, -a[1], 0.0))
    high = np.maximum(np.abs(a[0]), np.abs(a[1]))
    return low, high


def sqrt(a: Interval) -> Interval:
    """√a on the non-negative part of a (√ is correctly rounded)."""
    return np.maximum(_down(np.sqrt(np.maximum(a[0], 0.0))), 0.0), _up(np.sqrt(np.maximum(a[1], 0)))


def _holds_point(lo: np.ndarray, hi: np.ndarray, offset: float) -> np.ndarray:
    """Whether [lo, hi] holds offset + 2πk for an integer k (conservatively: yes when close)."""
    k_lo = np.ceil((lo - offset) / _TWO_PI - _PERIOD_SLACK)
    k_hi = np.floor((hi - offset) / _TWO_PI + _PERIOD_SLACK)
    return k_lo <= k_hi


def _trig(
    a: Interval, fun: Callable[[np.ndarray], np.ndarray], at_max: float, at_min: float
) -> Interval:
    lo, hi = a
    f_lo, f_hi = fun(lo), fun(hi)
    low = np.minimum(f_lo, f_hi) - _TRIG_ABS
    high = np.maximum(f_lo, f_hi) + _TRIG_ABS
    wide = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi - lo >= _TWO_PI)
    with np.errstate(invalid="ignore"):
        high = np.where(wide | _holds_point(lo, hi, at_max), 1.0, high)
        low = np.where(wide | _holds_point(lo, hi, at_min), -1.0, low)
    return np.maximum(low, -1.0), np.minimum(high, 1.0)


def sin(a: Interval) -> Interval:
    """sin over an interval: endpoints, and ±1 where the interval holds π/2 + 2πk / −π/2 + 2πk."""
    return _trig(a, np.sin, 0.5 * math.pi, -0.5 * math.pi)


def cos(a: Interval) -> Interval:
    """cos over an interval: endpoints, and ±1 where the interval holds 2πk / π + 2πk."""
    return _trig(a, np.cos, 0.0, math.pi)


def exp(a: Interval) -> Interval:
    """exp (monotone), widened by a relative 2e-15."""
    with np.errstate(over="ignore"):
        return np.exp(a[0]) * (1 - _EXP_REL), np.exp(a[1]) * (1 + _EXP_REL)


def log(a: Interval) -> Interval:
    """log (monotone) on the positive part of a."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lo, hi = np.log(np.maximum(a[0], 0.0)), np.log(a[1])
    return lo - _EXP_REL * (np.abs(lo) + 1), hi + _EXP_REL * (np.abs(hi) + 1)


def power(a: Interval, b: Interval) -> Interval:
    """a^b: integer powers exactly as repeated products; otherwise exp(b log a) for a > 0."""
    b_lo, b_hi = np.asarray(b[0]), np.asarray(b[1])
    if b_lo.size and np.all(b_lo == b_hi) and np.all(b_lo == b_lo.flat[0]):
        k = float(b_lo.flat[0])
        if k == int(k) and abs(k) <= 64:
            return _int_power(a, int(k))
    return exp(mul(b, log(a)))


def _int_power(a: Interval, k: int) -> Interval:
    if k == 0:
        one = np.ones_like(np.asarray(a[0], dtype=float))
        return one, one
    if k < 0:
        p = _int_power(a, -k)
        one = np.ones_like(np.asarray(p[0], dtype=float))
        return div((one, one), p)
    result: Interval | None = None
    base = a
    while k:  # square-and-multiply; squaring keeps even powers non-negative
        if k & 1:
            result = base if result is None else mul(result, base)
        k >>= 1
        if k:
            base = sq(base)
    if result is None:  # not reached: k >= 1 has a bit set
        raise AssertionError("square-and-multiply multiplied no factor")
    return result


def _compare(a: Interval, b: Interval, strict: bool) -> Interval:
    if strict:  # a < b
        true, false = a[1] < b[0], a[0] >= b[1]
    else:  # a <= b
        true, false = a[1] <= b[0], a[0] > b[1]
    lo = np.where(true, 1.0, 0.0)
    hi = np.where(false, 0.0, 1.0)
    return lo, hi


def _truth(a: Interval) -> tuple[np.ndarray, np.ndarray]:
    """(surely true, surely false) of a as a boolean (non-zero is true)."""
    return (a[0] > 0) | (a[1] < 0), (a[0] == 0) & (a[1] == 0)


def _logic(true: np.ndarray, false: np.ndarray) -> Interval:
    return np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0)


def _not(a: Interval) -> Interval:
    t, f = _truth(a)
    return _logic(f, t)


def _and(a: Interval, b: Interval) -> Interval:
    (ta, fa), (tb, fb) = _truth(a), _truth(b)
    return _logic(ta & tb, fa | fb)


def _or(a: Interval, b: Interval) -> Interval:
    (ta, fa), (tb, fb) = _truth(a), _truth(b)
    return _logic(ta | tb, fa & fb)


def _eq(a: Interval, b: Interval) -> Interval:
    point_equal = (a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0])
    disjoint = (a[1] < b[0]) | (b[1] < a[0])
    return _logic(point_equal, disjoint)


def if_else_zero(c: Interval, x: Interval) -> Interval:
    """c ? x : 0 — x where c is surely non-zero, 0 where surely zero, their hull otherwise."""
    surely_zero = (c[0] == 0) & (c[1] == 0)
    surely_true = (c[0] > 0) | (c[1] < 0)
    lo = np.where(surely_zero, 0.0, np.where(surely_true, x[0], np.minimum(x[0], 0.0)))
    hi = np.where(surely_zero, 0.0, np.where(surely_true, x[1], np.maximum(x[1], 0.0)))
    return lo, hi


def _fmin(a: Interval, b: Interval) -> Interval:
    return np.minimum(a[0], b[0]), np.minimum(a[1], b[1])


def _fmax(a: Interval, b: Interval) -> Interval:
    return np.maximum(a[0], b[0]), np.maximum(a[1], b[1])


def _atan(a: Interval) -> Interval:
    return _down(np.arctan(a[0]) - 1e-15), _up(np.arctan(a[1]) + 1e-15)


def _tanh(a: Interval) -> Interval:
    return np.maximum(np.tanh(a[0]) - 1e-15, -1.0), np.minimum(np.tanh(a[1]) + 1e-15, 1.0)


_UNARY = {
    ca.OP_NEG: neg,
    ca.OP_SQ: sq,
    ca.OP_SQRT: sqrt,
    ca.OP_SIN: sin,
    ca.OP_COS: cos,
    ca.OP_EXP: exp,
    ca.OP_LOG: log,
    ca.OP_FABS: fabs,
    ca.OP_ATAN: _atan,
    ca.OP_TANH: _tanh,
    ca.OP_TWICE: lambda a: (2.0 * a[0], 2.0 * a[1]),  # exact
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NOT: _not,
    ca.OP_INV: lambda a: div((np.ones_like(a[0]), np.ones_like(a[0])), a),
}
_BINARY = {
    ca.OP_ADD: add,
    ca.OP_SUB: sub,
    ca.OP_MUL: mul,
    ca.OP_DIV: div,
    ca.OP_POW: power,
    ca.OP_CONSTPOW: power,
    ca.OP_LT: lambda a, b: _compare(a, b, True),
    ca.OP_LE: lambda a, b: _compare(a, b, False),
    ca.OP_AND: _and,
    ca.OP_OR: _or,
    ca.OP_EQ: _eq,
    ca.OP_NE: lambda a, b: _not(_eq(a, b)),
    ca.OP_FMIN: _fmin,
    ca.OP_FMAX: _fmax,
    ca.OP_IF_ELSE_ZERO: if_else_zero,
}
_OP_NAMES = {getattr(ca, k): k for k in dir(ca) if k.startswith("OP_")}


_COMPARISONS = (ca.OP_LE, ca.OP_LT)


def _is_selector(nodes: dict, operands: tuple) -> bool:
    """Whether a division is CasADi's derivative selector (a≤b) / ((a≤b) + (b≤a)).

    CasADi differentiates fmin/fmax into this ratio. Its denominator is ≥ 1 (a ≤ b or b ≤ a
    always holds), which plain interval division cannot know: it would see [0, 2] and give
    an unbounded result at every box straddling the kink.
    """
    num, den = operands
    if num not in nodes or den not in nodes:
        return False
    op_n, args_n = nodes[num]
    op_d, args_d = nodes[den]
    if op_n not in _COMPARISONS or op_d != ca.OP_ADD or args_d[0] != num:
        return False
    other = nodes.get(args_d[1])
    return other is not None and other[0] in _COMPARISONS and other[1] == args_n[::-1]


def _selector_ratio(p: Interval, den: Interval) -> Interval:
    """p / den for p = (a≤b) ∈ {0, 1} and den = p + (b≤a) ∈ {1, 2}: a value in [0, 1]."""
    sure1, sure0 = p[0] >= 1, p[1] <= 0
    with np.errstate(divide="ignore"):
        lo = np.where(sure1, _down(1.0 / np.maximum(den[1], 1.0)), 0.0)
        hi = np.where(sure0, 0.0, np.where(sure1, _up(1.0 / np.maximum(den[0], 1.0)), 1.0))
    return lo, np.minimum(hi, 1.0)


class UnsupportedOperation(ValueError):
    """The Function uses an operation the interval interpreter does not know."""


class IntervalFunction:
    """Evaluate an SX :class:`casadi.Function` over intervals.

    ``IntervalFunction(f)(x0, x1, ...)``: each argument is an interval ``(lo, hi)`` of arrays
    of shape ``(nnz_i, B)`` (``B`` boxes; a ``(nnz_i, 1)`` or ``(nnz_i,)`` array broadcasts),
    one per input of ``f``. Returns one interval per output, arrays of shape
    ``(numel_k, B)`` in column-major order (structural zeros are exact zeros).
    """

    def __init__(self, f: ca.Function) -> None:
        if not f.is_a("SXFunction"):
            raise TypeError("IntervalFunction needs an SX Function")
        self.function = f
        self._n_work = f.sz_w()
        program: list[_Step] = []
        writer: dict[int, int] = {}  # work slot -> instruction that last wrote it
        nodes: dict[int, tuple] = {}  # instruction -> (op, writers of its operands)
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins = list(f.instruction_input(k))
            outs = list(f.instruction_output(k))
            if op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST):
                nodes[k] = (op, tuple(writer.get(i) for i in ins))
            if op != ca.OP_OUTPUT:
                writer[outs[0]] = k
            if op == ca.OP_DIV and _is_selector(nodes, nodes[k][1]):
                program.append((op, outs[0], (ins[0], ins[1]), _selector_ratio))
            elif op == ca.OP_CONST:
                program.append((op, outs[0], None, float(f.instruction_constant(k))))
            elif op == ca.OP_INPUT:
                program.append((op, outs[0], (ins[0], ins[1]), None))
            elif op == ca.OP_OUTPUT:
                program.append((op, outs, ins[0], None))
            elif op in _UNARY:
                program.append((op, outs[0], ins[0], _UNARY[op]))
            elif op in _BINARY:
                program.append((op, outs[0], (ins[0], ins[1]), _BINARY[op]))
            else:
                raise UnsupportedOperation(
                    f"{f.name()}: operation {_OP_NAMES.get(op, op)} has no interval rule"
                )
        self._program = program
        # output k, nonzero j -> position in the dense column-major output
        self._out_rows = [f.sparsity_out(k).find() for k in range(f.n_out())]
        self._out_numel = [f.sparsity_out(k).numel() for k in range(f.n_out())]

    def __call__(self, *inputs: Sequence) -> list[Interval]:
        f = self.function
        if len(inputs) != f.n_in():
            raise ValueError(f"{f.name()}: expected {f.n_in()} inputs, got {len(inputs)}")
        ins = []
        width = 1
        for lo, hi in inputs:
            lo = np.asarray(lo, dtype=float)
            hi = np.asarray(hi, dtype=float)
            if lo.ndim == 1:
                lo, hi = lo[:, None], hi[:, None]
            width = max(width, lo.shape[1])
            ins.append((lo, hi))
        work: list = [None] * self._n_work
        outs_lo = [np.zeros((m, width)) for m in self._out_numel]
        outs_hi = [np.zeros((m, width)) for m in self._out_numel]
        for op, out, arg, extra in self._program:
            if op == ca.OP_CONST:
                c = np.float64(extra)
                work[out] = (c, c)
            elif op == ca.OP_INPUT:
                lo, hi = ins[arg[0]]
                work[out] = (lo[arg[1]], hi[arg[1]])
            elif op == ca.OP_OUTPUT:
                k, nz = out
                row = self._out_rows[k][nz]
                lo, hi = work[arg]
                outs_lo[k][row] = lo
                outs_hi[k][row] = hi
            elif isinstance(arg, tuple):
                work[out] = extra(work[arg[0]], work[arg[1]])
            else:
                work[out] = extra(work[arg])
        return list(zip(outs_lo, outs_hi, strict=False))


def point(x: npt.ArrayLike) -> Interval:
    """A degenerate interval [x, x]."""
    x = np.asarray(x, dtype=float)
    return x, x


def invariant_coordinates(f: ca.Function, input_index: int, rows: Sequence[int]) -> list[int]:
    """Entries of input ``input_index`` (among ``rows``) that a symmetry of f makes irrelevant.

    A structural pass over the instruction list tracks which work slots hold an affine form
    L·x (+ terms free of x) of these entries, through +, −, negation, doubling and products
    with constants, all in exact rational arithmetic. Every other use of such a slot records
    its L. f then depends on x only through the recorded forms, so f(x + s) = f(x) for every
    s in their common null space (e.g. s = (1, …, 1) for absolute link angles, where M and C
    see angle differences only; s = e_1 for relative angles, where M ignores q_1). Returns
    one pivot coordinate per null-space direction: with f 2π-periodic in each entry
    (revolute joints), every x is equivalent to one with these coordinates at 0.
    """
    rows = list(rows)
    index = {r: k for k, r in enumerate(rows)}
    free, dep = "free", "dep"
    status: dict[int, str | _Form] = {}  # slot -> free | dep | a form L
    consts: dict[int, float] = {}
    recorded: list[_Form] = []

    def get(slot: int) -> str | _Form:
        return status.get(slot, free)

    def record(st: str | _Form) -> None:
        if isinstance(st, tuple):
            recorded.append(st)

    def combine(op: int, a: str | _Form, b: str | _Form, ia: int, ib: int) -> str | _Form:
        if op in (ca.OP_ADD, ca.OP_SUB) and (isinstance(a, tuple) or isinstance(b, tuple)):
            if isinstance(a, tuple) and isinstance(b, tuple):
                sign = 1 if op == ca.OP_ADD else -1
                return tuple(x + sign * y for x, y in zip(a, b, strict=False))
            if a == dep or b == dep:
                record(a)
                record(b)
                return dep
            if isinstance(a, tuple):  # a form ± a term free of x
                return a
            if isinstance(b, tuple):  # a term free of x ± a form
                return tuple(-x for x in b) if op == ca.OP_SUB else b
        if op == ca.OP_MUL and (isinstance(a, tuple) or isinstance(b, tuple)):
            form, other = (a, ib) if isinstance(a, tuple) else (b, ia)
            if isinstance(form, tuple) and other in consts and get(other) == free:
                c = Fraction(consts[other])
                return tuple(c * x for x in form)
        record(a)
        record(b)
        return dep if dep in (a, b) or isinstance(a, tuple) or isinstance(b, tuple) else free

    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = list(f.instruction_input(k))
        outs = list(f.instruction_output(k))
        if op == ca.OP_OUTPUT:
            record(get(ins[0]))
            continue
        out = outs[0]
        new: str | _Form
        if op == ca.OP_CONST:
            new = free
            consts[out] = float(f.instruction_constant(k))
        elif op == ca.OP_INPUT:
            if ins[0] == input_index and ins[1] in index:
                new = tuple(Fraction(int(j == index[ins[1]])) for j in range(len(rows)))
            else:
                new = free
        elif op in (ca.OP_NEG, ca.OP_TWICE, ca.OP_ASSIGN):
            a = get(ins[0])
            factor = {ca.OP_NEG: -1, ca.OP_TWICE: 2, ca.OP_ASSIGN: 1}[op]
            new = tuple(factor * x for x in a) if isinstance(a, tuple) else a
        elif len(ins) == 2:
            new = combine(op, get(ins[0]), get(ins[1]), ins[0], ins[1])
        else:
            a = get(ins[0]) if ins else free
            record(a)
            new = dep if a != free else free
        if op != ca.OP_CONST:
            consts.pop(out, None)
        status[out] = new
    return _null_pivots(recorded, len(rows), rows)


def even_in(f: ca.Function, input_index: int, rows: Sequence[int]) -> bool:
    """Whether f(−x) = f(x) for the entries ``rows`` of input ``input_index`` (the others held).

    A structural pass like :func:`invariant_coordinates`: work slots holding a linear form L·x
    of these entries (no term free of x: an offset would break the symmetry) through +, −,
    negation, doubling and products with constants; every other use of such a slot must be
    cos, a square or an absolute value (even functions), whose results — and anything
    computed from them — are even in x. Any other use (sin of a form, a form plus an x-free
    term, a form reaching an output) answers False: the check is sufficient, not necessary.
    """
    rows = list(rows)
    index = {r: k for k, r in enumerate(rows)}
    status: dict[int, tuple[float, ...] | None] = {}  # slot -> None (even or free of x) | a form
    consts: dict[int, float] = {}
    even_ops = (ca.OP_COS, ca.OP_SQ, ca.OP_FABS)
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = list(f.instruction_input(k))
        outs = list(f.instruction_output(k))
        if op == ca.OP_OUTPUT:
            if status.get(ins[0]) is not None:
                return False
            continue
        out = outs[0]
        new: tuple[float, ...] | None = None
        if op == ca.OP_CONST:
            consts[out] = float(f.instruction_constant(k))
        elif op == ca.OP_INPUT:
            if ins[0] == input_index and ins[1] in index:
                new = tuple(int(j == index[ins[1]]) for j in range(len(rows)))
        elif op in (ca.OP_NEG, ca.OP_TWICE, ca.OP_ASSIGN):
            a = status.get(ins[0])
            factor = {ca.OP_NEG: -1, ca.OP_TWICE: 2, ca.OP_ASSIGN: 1}[op]
            new = tuple(factor * x for x in a) if isinstance(a, tuple) else None
        elif len(ins) == 2:
            a, b = status.get(ins[0]), status.get(ins[1])
            if isinstance(a, tuple) or isinstance(b, tuple):
                if op in (ca.OP_ADD, ca.OP_SUB) and isinstance(a, tuple) and isinstance(b, tuple):
                    sign = 1 if op == ca.OP_ADD else -1
                    new = tuple(x + sign * y for x, y in zip(a, b, strict=False))
                elif op == ca.OP_MUL:
                    form, other = (a, ins[1]) if isinstance(a, tuple) else (b, ins[0])
                    if form is None or other not in consts or status.get(other) is not None:
                        return False
                    new = tuple(consts[other] * x for x in form)
                else:
                    return False
        else:
            a = status.get(ins[0]) if ins else None
            if isinstance(a, tuple) and op not in even_ops:
                return False
        if op != ca.OP_CONST:
            consts.pop(out, None)
        status[out] = new
    return True


def _null_pivots(forms: list[tuple], n: int, rows: list[int]) -> list[int]:
    """Pivot coordinates of the null space of the forms (exact Gaussian elimination)."""
    matrix = [list(r) for r in {tuple(r) for r in forms} if any(r)]
    pivots: list[int] = []
    r = 0
    for col in reversed(range(n)):  # pivots from the last columns: the first ones get fixed
        pivot = next((i for i in range(r, len(matrix)) if matrix[i][col] != 0), None)
        if pivot is None:
            continue
        matrix[r], matrix[pivot] = matrix[pivot], matrix[r]
        p = matrix[r][col]
        matrix[r] = [x / p for x in matrix[r]]
        for i in range(len(matrix)):
            if i != r and matrix[i][col] != 0:
                factor = matrix[i][col]
                matrix[i] = [x - factor * y for x, y in zip(matrix[i], matrix[r], strict=False)]
        pivots.append(col)
        r += 1
    free_cols = [c for c in range(n) if c not in pivots]
    # null-space basis: one vector per free column, with a 1 there and 0 in the other free
    # columns, so those free columns can all be set to 0 at once
    return [rows[c] for c in free_cols]
