"""Evaluate a CasADi SX Function at many points at once: one numpy operation per instruction.

CasADi's virtual machine (also behind ``Function.map``) runs the whole instruction list once
per point; for the ~10⁴ grid points of a run that is ~4 ns per instruction and point.
:class:`ColumnFunction` runs the instruction list once, each instruction a numpy operation
on a row of all points, which is about twice as fast for the closed loop's outputs and gives
the same numbers (the same IEEE operations; libm and numpy may differ in the last bit of a
``pow`` or ``exp``). Functions with an operation it does not know raise
:class:`UnsupportedOperation` at construction, so callers can fall back to ``map``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

_UNARY: dict[int, Callable[..., Any]] = {
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NEG: np.negative,
    ca.OP_SQ: np.square,
    ca.OP_TWICE: lambda a: 2.0 * a,
    ca.OP_INV: lambda a: 1.0 / a,
    ca.OP_SQRT: np.sqrt,
    ca.OP_FABS: np.abs,
    ca.OP_SIN: np.sin,
    ca.OP_COS: np.cos,
    ca.OP_TAN: np.tan,
    ca.OP_ATAN: np.arctan,
    ca.OP_TANH: np.tanh,
    ca.OP_EXP: np.exp,
    ca.OP_LOG: np.log,
}
_BINARY: dict[int, Callable[..., Any]] = {
    ca.OP_ADD: np.add,
    ca.OP_SUB: np.subtract,
    ca.OP_MUL: np.multiply,
    ca.OP_DIV: np.divide,
    ca.OP_POW: np.power,
    ca.OP_CONSTPOW: np.power,
    ca.OP_ATAN2: np.arctan2,
    ca.OP_FMIN: np.fmin,
    ca.OP_FMAX: np.fmax,
}


class UnsupportedOperation(ValueError):
    """The Function uses an operation :class:`ColumnFunction` does not evaluate."""


class ColumnFunction:
    """``ColumnFunction(f)(a0, a1, ...)`` for an SX Function ``f`` with dense inputs and
    outputs: argument i is an array (m, nnz_i) of m points (or (nnz_i,), the same for every
    point); the result is one array (m, nnz_k) per output, written into ``out`` if given."""

    def __init__(self, f: ca.Function) -> None:
        if not f.is_a("SXFunction"):
            raise UnsupportedOperation(f"{f.name()} is not an SX Function")
        program = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            if op not in (ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, *_UNARY, *_BINARY):
                raise UnsupportedOperation(f"{f.name()}: operation {op}")
            ins, outs = list(f.instruction_input(k)), list(f.instruction_output(k))
            constant = f.instruction_constant(k) if op == ca.OP_CONST else 0.0
            program.append((op, ins, outs, constant))
        self.function = f
        self._program = program
        self._work = f.sz_w()
        self._nnz_out = [f.nnz_out(i) for i in range(f.n_out())]

    def __call__(
        self, *inputs: np.ndarray, out: Sequence[np.ndarray] | None = None
    ) -> list[np.ndarray]:
        rows = max((a.shape[0] for a in inputs if np.ndim(a) == 2), default=1)
        columns = [np.asarray(a, dtype=float).T for a in inputs]  # (nnz_i, m) or (nnz_i,)
        if out is None:
            out = [np.zeros((rows, nnz)) for nnz in self._nnz_out]
        work: list = [None] * self._work
        for op, ins, outs, constant in self._program:
            if op == ca.OP_CONST:
                work[outs[0]] = constant
            elif op == ca.OP_INPUT:
                work[outs[0]] = columns[ins[0]][ins[1]]
            elif op == ca.OP_OUTPUT:
                out[outs[0]][:, outs[1]] = work[ins[0]]
            elif op in _UNARY:
                work[outs[0]] = _UNARY[op](work[ins[0]])
            else:
                work[outs[0]] = _BINARY[op](work[ins[0]], work[ins[1]])
        return list(out)
