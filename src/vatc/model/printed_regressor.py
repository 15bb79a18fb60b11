"""The paper's printed regressor Φ_d and known part Λ (section 3), and where they differ from
the derivation (docs/errata.md, erratum 1).

The printed forms are encoded ONCE here, as the claim under test (:func:`printed_regressor`,
:func:`printed_known_part`); nothing about where they are wrong is written down. The
comparison (:func:`compare_printed`) computes it:

1. Both the derived Φ (``ManipulatorModel.regressor``) and the printed one are split, row by
   row, into the coefficient of each v_j (∂/∂v_j at v = w = 0), of each w_i w_j (½ ∂²/∂w_i²
   for i = j, ∂²/∂w_i∂w_j for i < j, at v = w = 0) and the gravity part (v = w = 0). Each
   coefficient is a function of q alone. That the split is exact (no other terms) is checked
   on random (v, w, q): ``decomposition_residual``.
2. Each coefficient function is identified by a least-squares fit over sample q to the basis
   {1, cos(q_j − q_i), sin(q_j − q_i) (i < j), sin q_i, cos q_i}, which spans every such
   coefficient of a planar arm in absolute angles (``fit_residual`` says how exactly).
3. A term *differs* when derived − printed, evaluated exactly (not the fit), is non-zero on
   the sample.

Φ_d = Φ(q̈_d, q̇_d, q_d): v stands for q̈_d, w for q̇_d.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vatc.model.description import ArmDescription
from vatc.model.dynamics import ManipulatorModel

FIT_SAMPLES = 64
RTOL = 1e-9
# A length variant of the paper arm (l1 ≠ l2, both ≠ 1): the printed forms mix l1 and l2 in
# a way that only l1 = l2 = 1 hides.
VARIANT_LENGTHS = (0.5, 2.0)


# -- the claim under test: section 3 of the paper, as printed -----------------------------
def printed_regressor(v: ca.SX, w: ca.SX, q: ca.SX, l1: float, l2: float, g: float) -> ca.SX:
    """Φ_d as printed in section 3 (θ = [m2]), with v = q̈_d, w = q̇_d, q = q_d.

    row 1: l1² q̈1 + l1 l2 c21 q̈2 − l2 s21 q̇2² − g sin q1
    row 2: l1 l2 c21 q̈1 + l2² q̈2 − l2 s21 q̇1² − g sin q2,
    c21 = cos(q2 − q1), s21 = sin(q2 − q1).
    """
    c21, s21 = ca.cos(q[1] - q[0]), ca.sin(q[1] - q[0])
    row1 = l1**2 * v[0] + l1 * l2 * c21 * v[1] - l2 * s21 * w[1] ** 2 - g * ca.sin(q[0])
    row2 = l1 * l2 * c21 * v[0] + l2**2 * v[1] - l2 * s21 * w[0] ** 2 - g * ca.sin(q[1])
    return ca.vertcat(row1, row2)


def printed_known_part(
    v: ca.SX, w: ca.SX, q: ca.SX, m1: float, l1: float, l2: float, g: float
) -> ca.SX:
    """Λ as printed in section 3: [m1 (l1² q̈1 − l2 g sin q1), 0]."""
    return ca.vertcat(m1 * (l1**2 * v[0] - l2 * g * ca.sin(q[0])), 0 * v[1])


# -- the comparison ------------------------------------------------------------------------
def is_paper_form(description: ArmDescription) -> bool:
    """Whether the printed forms apply: two links, absolute angles, θ = [m2]."""
    return (
        description.n == 2 and description.angles == "absolute" and description.unknown == ("m2",)
    )


def length_variant(
    description: ArmDescription, lengths: tuple[float, float] = VARIANT_LENGTHS
) -> ArmDescription:
    """The same arm with link lengths ``lengths``, each link's geometry scaled with it."""
    changes = {}
    for i, (link, new) in enumerate(zip(description.links, lengths, strict=True), start=1):
        f = new / link.l
        changes.update({f"l{i}": new, f"lc{i}": link.lc * f, f"I{i}": link.I * f * f})
    return dataclasses.replace(
        description.with_parameters(**changes),
        name=f"{description.name}-l1={lengths[0]:g}-l2={lengths[1]:g}",
    )


def basis_names(n: int) -> list[str]:
    """Names of the fit basis: 1, c{j}{i}, s{j}{i} (i < j, the paper's c21 = cos(q2 − q1)),
    sin q{i}, cos q{i}."""
    names = ["1"]
    for i in range(1, n + 1):
        for j in range(i + 1, n + 1):
            names += [f"c{j}{i}", f"s{j}{i}"]
    for i in range(1, n + 1):
        names += [f"sin q{i}", f"cos q{i}"]
    return names


def basis_values(q: np.ndarray) -> np.ndarray:
    """The basis at sample angles q (n, N) -> (N, len(basis_names(n)))."""
    n = q.shape[0]
    cols = [np.ones(q.shape[1])]
    for i in range(n):
        for j in range(i + 1, n):
            cols += [np.cos(q[j] - q[i]), np.sin(q[j] - q[i])]
    for i in range(n):
        cols += [np.sin(q[i]), np.cos(q[i])]
    return np.column_stack(cols)


def format_combination(coefficients: Sequence[float], names: Sequence[str], tol: float) -> str:
    """A fitted combination as text, e.g. ``c21``, ``-9.81 sin q1``, ``1 + 2 c21``; ``0``."""
    parts = []
    for c, name in zip(coefficients, names, strict=True):
        if abs(c) <= tol:
            continue
        mag = f"{abs(c):.6g}"
        if name == "1":
            body = mag
        elif mag == "1":
            body = name
        else:
            body = f"{mag} {name}"
        parts.append(("-" if c < 0 else "+", body))
    if not parts:
        return "0"
    text = ("-" if parts[0][0] == "-" else "") + parts[0][1]
    for sign, body in parts[1:]:
        text += f" {sign} {body}"
    return text


def term_names(n: int) -> list[str]:
    """The terms of one row: q̈_dj, then q̇_di q̇_dj (i ≤ j), then the gravity part."""
    names = [f"ddq_d{j}" for j in range(1, n + 1)]
    for i in range(1, n + 1):
        for j in range(i, n + 1):
            names.append(f"dq_d{i}^2" if i == j else f"dq_d{i} dq_d{j}")
    return names + ["gravity"]


def decompose(expr: ca.SX, v: ca.SX, w: ca.SX) -> ca.SX:
    """Split each row of f(v, w, q) into coefficients of v_j, w_i w_j (i ≤ j) and f(0, 0, q).

    Returns an (rows, terms) SX in q only, in the order of :func:`term_names`.
    """
    n = v.numel()
    vw = ca.vertcat(v, w)

    def at_rest(e):
        return ca.substitute(e, vw, ca.SX.zeros(2 * n))

    rows = []
    for r in range(expr.numel()):
        f = expr[r]
        coefs = [at_rest(ca.jacobian(f, v[j])) for j in range(n)]
        hess = ca.hessian(f, w)[0]
        for i in range(n):
            for j in range(i, n):
                # f ∋ a w_i² with ∂²/∂w_i² = 2a; b w_i w_j with ∂²/∂w_i∂w_j = b.
                coefs.append(at_rest(hess[i, i] / 2 if i == j else hess[i, j]))
        coefs.append(at_rest(f))
        rows.append(ca.horzcat(*coefs))
    return ca.vertcat(*rows)


def recompose(coefs: ca.SX, v: ca.SX, w: ca.SX) -> ca.SX:
    """The inverse of :func:`decompose`: Σ_j a_j v_j + Σ_{i≤j} b_ij w_i w_j + c."""
    n = v.numel()
    monomials = [v[j] for j in range(n)]
    monomials += [w[i] * w[j] for i in range(n) for j in range(i, n)]
    monomials.append(1)
    return ca.mtimes(coefs, ca.vertcat(*monomials))


@dataclass(frozen=True)
class TermComparison:
    """One term of one row: derived and printed coefficient (as fitted functions of q)."""

    quantity: str  # "Phi_d" or "Lambda"
    row: int  # 1-based
    term: str
    derived: str
    printed: str
    difference: str  # derived − printed, fitted
    max_difference: float  # max |derived − printed| over the sample q, evaluated exactly
    differs: bool


@dataclass(frozen=True)
class PrintedComparison:
    """The printed Φ_d and Λ of section 3 against the derivation for one arm."""

    arm: str
    gravity_angle: float
    l1: float
    l2: float
    terms: tuple[TermComparison, ...]
    decomposition_residual: float  # max |f − recompose(decompose(f))| on random (v, w, q)
    fit_residual: float  # max |basis fit − coefficient| on the sample q
    samples: int

    def differing(self) -> list[TermComparison]:
        return [t for t in self.terms if t.differs]


def compare_printed(
    description: ArmDescription, samples: int = FIT_SAMPLES, seed: int = 0
) -> PrintedComparison:
    """Compute where the derived Φ_d and Λ differ from the printed ones (docs/errata.md erratum 1).

    The printed forms are evaluated with this arm's l1, l2, m1 and g.
    """
    if not is_paper_form(description):
        raise ValueError("the printed forms are for two links, absolute angles, theta = [m2]")
    model = ManipulatorModel(description)
    n = model.n
    v, w, q = ca.SX.sym("v", n), ca.SX.sym("w", n), ca.SX.sym("q", n)
    l1, l2 = (link.l for link in description.links)
    m1, grav = description.links[0].m, description.gravity
    pairs = {
        "Phi_d": (
            model.regressor(v, w, q, model.theta0),
            printed_regressor(v, w, q, l1, l2, grav),
        ),
        "Lambda": (
            model.known_part(v, w, q, model.theta0),
            printed_known_part(v, w, q, m1, l1, l2, grav),
        ),
    }
    rng = np.random.default_rng(seed)
    qs = rng.uniform(-np.pi, np.pi, (n, samples))
    vs, ws = rng.uniform(-50, 50, (n, samples)), rng.uniform(-10, 10, (n, samples))
    basis = basis_values(qs)
    names, terms = basis_names(n), term_names(n)
    out: list[TermComparison] = []
    decomposition_residual = fit_residual = 0.0
    for quantity, (derived, printed) in pairs.items():
        parts = {"derived": derived, "printed": printed, "difference": derived - printed}
        coefs = {k: decompose(e, v, w) for k, e in parts.items()}
        for k, e in parts.items():
            # Exactness of the split: f == recompose(decompose(f)) on random (v, w, q).
            gap = ca.Function("gap", [v, w, q], [e - recompose(coefs[k], v, w)])
            gaps = np.array(gap.map(samples)(vs, ws, qs))
            decomposition_residual = max(decomposition_residual, float(np.max(np.abs(gaps))))
        # values[k]: (samples, rows, terms), each coefficient evaluated exactly at sample q.
        values = {
            k: np.array(ca.Function("c", [q], [ca.vec(c)]).map(samples)(qs))
            .T.reshape(samples, len(terms), -1)
            .transpose(0, 2, 1)
            for k, c in coefs.items()
        }
        scale = max(1.0, float(np.max(np.abs(values["derived"]))))
        tol = RTOL * scale
        for r in range(values["derived"].shape[1]):
            for t, term in enumerate(terms):
                cols = {k: values[k][:, r, t] for k in values}
                if max(np.max(np.abs(c)) for c in cols.values()) <= tol:
                    continue  # a term neither form has
                fitted = {}
                for k, col in cols.items():
                    x, *_ = np.linalg.lstsq(basis, col, rcond=None)
                    fit_residual = max(fit_residual, float(np.max(np.abs(basis @ x - col))))
                    fitted[k] = format_combination(x, names, tol)
                gap = float(np.max(np.abs(cols["difference"])))
                out.append(
                    TermComparison(
                        quantity=quantity,
                        row=r + 1,
                        term=term,
                        derived=fitted["derived"],
                        printed=fitted["printed"],
                        difference=fitted["difference"],
                        max_difference=gap,
                        differs=gap > tol,
                    )
                )
    return PrintedComparison(
        arm=description.name,
        gravity_angle=description.gravity_angle,
        l1=l1,
        l2=l2,
        terms=tuple(out),
        decomposition_residual=decomposition_residual,
        fit_residual=fit_residual,
        samples=samples,
    )
