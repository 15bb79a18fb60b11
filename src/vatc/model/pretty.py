"""The model's expressions, simplified and printed: M, C, g, Φ, Λ as a reader writes them.

CasADi's own printing shows the expression graph (``@1=(q_1-q_0), ...``). This module reads
an ``SX`` expression back into a sum of monomials with float coefficients — the factors are
parameters, joint variables and sin/cos of a linear combination of joint angles — collects
like terms, drops zero ones, and prints the sum as text, LaTeX or a plain arithmetic
expression (``*``, ``**``, ``sin``, ``cos``) that Python can evaluate. The dynamics of a
serial arm are such sums (the entries of M, C, g, Φ and Λ are polynomials in the parameters,
the velocities and sin/cos of the angles), so nothing is lost; an operation outside that
class (a square root, a division by a variable) raises :class:`UnsupportedExpression`.

sin(x + kπ) and cos(x + kπ) are reduced to ±sin x, ±cos x, and a trigonometric argument is
signed so that its first term is positive (sin(−x) = −sin x, cos(−x) = cos x).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca

if TYPE_CHECKING:
    from vatc.model.dynamics import ManipulatorModel

#: a monomial: sorted ((factor, power), ...); a polynomial: monomial -> coefficient
Monomial = tuple[tuple[str, int], ...]
Poly = dict[Monomial, float]
_EPS = 1e-12


class UnsupportedExpression(ValueError):
    """An expression that is not a polynomial in parameters, velocities and sin/cos."""


def _const(c: float) -> Poly:
    return {(): float(c)} if c != 0 else {}


def _add(a: Poly, b: Poly, sign: float = 1.0) -> Poly:
    out = dict(a)
    for m, c in b.items():
        out[m] = out.get(m, 0.0) + sign * c
    return {m: c for m, c in out.items() if abs(c) > _EPS}


def _mul_monomials(a: Monomial, b: Monomial) -> Monomial:
    powers: dict[str, int] = dict(a)
    for f, p in b:
        powers[f] = powers.get(f, 0) + p
    return tuple(sorted(powers.items()))


def _mul(a: Poly, b: Poly) -> Poly:
    out: Poly = {}
    for ma, ca_ in a.items():
        for mb, cb in b.items():
            m = _mul_monomials(ma, mb)
            out[m] = out.get(m, 0.0) + ca_ * cb
    return {m: c for m, c in out.items() if abs(c) > _EPS}


def _scale(a: Poly, c: float) -> Poly:
    return {m: v * c for m, v in a.items() if abs(v * c) > _EPS}


def _as_constant(a: Poly) -> float | None:
    if not a:
        return 0.0
    if set(a) == {()}:
        return a[()]
    return None


@dataclass(frozen=True)
class _Trig:
    """sin/cos of a linear combination of plain symbols, printed by the renderers."""

    func: str
    arg: Poly


_TRIG: dict[str, _Trig] = {}  # factor key -> its trigonometric function and argument


def _trig(func: str, arg: Poly) -> Poly:
    """sin/cos of ``arg`` as a factor, with kπ shifts and the sign of the argument reduced."""
    if any(len(m) > 1 or (m and m[0][1] != 1) for m in arg):
        raise UnsupportedExpression(f"{func} of a non-linear argument")
    value = _as_constant(arg)
    if value is not None:
        return _const(math.sin(value) if func == "sin" else math.cos(value))
    sign = 1.0
    shift = arg.get((), 0.0)
    k = round(shift / math.pi)
    if abs(shift - k * math.pi) < 1e-12:
        arg = {m: c for m, c in arg.items() if m != ()}
        sign *= -1.0 if k % 2 else 1.0
    first = min(arg)
    if arg[first] < 0:
        arg = _scale(arg, -1.0)
        if func == "sin":
            sign = -sign
    key = f"{func}({_render_plain(arg)})"
    _TRIG[key] = _Trig(func, arg)
    return {((key, 1),): sign}


def to_poly(expr: ca.SX) -> Poly:
    """A scalar ``SX`` as a polynomial (see the module docstring)."""
    memo: dict[int, Poly] = {}
    return _walk(expr, memo)


_UNARY: dict[int, Callable[[Poly], Poly]] = {
    ca.OP_NEG: lambda a: _scale(a, -1.0),
    ca.OP_TWICE: lambda a: _scale(a, 2.0),
    ca.OP_SQ: lambda a: _mul(a, a),
    ca.OP_SIN: lambda a: _trig("sin", a),
    ca.OP_COS: lambda a: _trig("cos", a),
    ca.OP_ASSIGN: lambda a: a,
}


def _walk(e: ca.SX, memo: dict[int, Poly]) -> Poly:
    key = e.element_hash()
    if key in memo:
        return memo[key]
    if e.is_constant():
        out = _const(float(e))
    elif e.is_symbolic():
        out = {((e.name(), 1),): 1.0}
    else:
        op = e.op()
        args = [_walk(e.dep(i), memo) for i in range(e.n_dep())]
        if op in _UNARY:
            out = _UNARY[op](args[0])
        elif op == ca.OP_ADD:
            out = _add(args[0], args[1])
        elif op == ca.OP_SUB:
            out = _add(args[0], args[1], -1.0)
        elif op == ca.OP_MUL:
            out = _mul(args[0], args[1])
        elif op in (ca.OP_DIV, ca.OP_INV):
            den = args[-1]
            c = _as_constant(den)
            if c is None or c == 0:
                raise UnsupportedExpression("a division by a non-constant")
            out = _scale(args[0] if op == ca.OP_DIV else _const(1.0), 1.0 / c)
        elif op in (ca.OP_CONSTPOW, ca.OP_POW):
            p = _as_constant(args[1])
            if p is None or p != int(p) or p < 0:
                raise UnsupportedExpression("a power that is not a natural number")
            out = _const(1.0)
            for _ in range(int(p)):
                out = _mul(out, args[0])
        else:
            raise UnsupportedExpression(f"the CasADi operation {op}")
    memo[key] = out
    return out


# -- rendering ------------------------------------------------------------------------------


def _number(c: float) -> str:
    return f"{c:.10g}"


def _order(m: Monomial) -> tuple:
    """Monomials by degree of the non-trigonometric factors, then by name."""
    return (sum(p for f, p in m if f not in _TRIG), m)


def _render(poly: Poly, factor: Callable[[str, int], str], times: str, minus: str = " - ") -> str:
    if not poly:
        return "0"
    parts = []
    for m in sorted(poly, key=_order):
        c = poly[m]
        # parameters and variables first, sin/cos last, as a reader writes a term
        factors = [factor(f, p) for f, p in sorted(m, key=lambda fp: (fp[0] in _TRIG, fp[0]))]
        mag = abs(c)
        if not factors:
            body = _number(mag)
        elif abs(mag - 1.0) < 1e-12:
            body = times.join(factors)
        else:
            body = times.join([_number(mag), *factors])
        parts.append((c < 0, body))
    first_neg, text = parts[0]
    out = (minus.strip() if first_neg else "") + text
    for neg, body in parts[1:]:
        out += (minus if neg else " + ") + body
    return out


def _render_plain(poly: Poly) -> str:
    def factor(f: str, p: int) -> str:
        return f if p == 1 else f"{f}**{p}"

    return _render(poly, factor, "*")


_SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


def _text_factor(f: str, p: int) -> str:
    if f in _TRIG:
        t = _TRIG[f]
        f = f"{t.func}({_render(t.arg, _text_factor, ' ', ' − ')})"
    return f if p == 1 else f + str(p).translate(_SUPERSCRIPT)


def _latex_symbol(name: str) -> str:
    """q1 -> q_{1}, dq1 -> \\dot{q}_{1}, lc2 -> l_{c2}, theta names as they are."""
    head = name.rstrip("0123456789")
    index = name[len(head) :]
    if not index:
        return name
    if head.startswith("d") and len(head) > 1:
        return rf"\dot{{{head[1:]}}}_{{{index}}}"
    if len(head) > 1:
        return f"{head[0]}_{{{head[1:]}{index}}}"
    return f"{head}_{{{index}}}"


def _latex_factor(f: str, p: int) -> str:
    if f in _TRIG:
        t = _TRIG[f]
        arg = _render(t.arg, _latex_factor, " ")
        body = rf"\{t.func}({arg})"
        return body if p == 1 else rf"\{t.func}^{{{p}}}({arg})"
    sym = _latex_symbol(f)
    return sym if p == 1 else f"{sym}^{{{p}}}"


def render(poly: Poly, style: str = "text") -> str:
    """``poly`` as ``"text"`` (unicode), ``"latex"`` or ``"plain"`` (Python arithmetic)."""
    if style == "plain":
        return _render_plain(poly)
    if style == "latex":
        return _render(poly, _latex_factor, " ")
    return _render(poly, _text_factor, " ", " − ")


def matrix(expr: ca.SX, style: str = "text") -> list[list[str]]:
    """Every entry of a matrix ``SX``, simplified and rendered in ``style``."""
    rows, cols = expr.shape
    return [[render(to_poly(expr[i, j]), style) for j in range(cols)] for i in range(rows)]


#: the expressions :func:`model_expressions` returns, with their arguments
EXPRESSIONS = {
    "M": "M(q)",
    "C": "C(q, dq)",
    "g": "g(q)",
    "Phi": "Phi(v, w, q)",
    "Lambda": "Lambda(v, w, q)",
}


def model_expressions(model: ManipulatorModel, *, drop_zero: bool = True) -> dict[str, ca.SX]:
    """M, C (Christoffel), g, Φ and Λ of P5 of ``model`` in plain symbols: joint variables
    ``q1, dq1, v1, w1, ...`` (1-based), the unknown parameters θ and the known ones θ0 by
    their names. ``drop_zero``: known parameters whose value is 0 (a point mass's I) are
    set to 0, so their terms vanish."""
    d = model.description
    n = d.n

    def joint(prefix: str) -> ca.SX:
        return ca.vertcat(*[ca.SX.sym(f"{prefix}{i + 1}") for i in range(n)])

    q, dq, v, w = joint("q"), joint("dq"), joint("v"), joint("w")
    theta = ca.vertcat(*[ca.SX.sym(name) for name in d.unknown])
    known = d.known_names()
    theta0 = ca.vertcat(
        *[
            ca.SX(0.0) if drop_zero and value == 0 else ca.SX.sym(name)
            for name, value in zip(known, model.theta0, strict=True)
        ]
    )
    return {
        "M": model.mass_matrix(q, theta, theta0),
        "C": model.coriolis(q, dq, theta, theta0),
        "g": model.gravity(q, theta, theta0),
        "Phi": model.regressor(v, w, q, theta0),
        "Lambda": model.known_part(v, w, q, theta0),
    }
