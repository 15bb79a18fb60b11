"""``vatc model check`` and ``vatc model show``: the model's properties, and the model itself.

``check`` prints the measured residuals of P1, P2, P5 and of linearity in θ
(:mod:`vatc.model.checks`) and, for the paper's arm (two links, absolute angles, θ = [m2]),
the computed table of where the printed Φ_d and Λ of section 3 differ from the derivation
(:mod:`vatc.model.printed_regressor`), for the scenario's arm and for a length variant
(l1 ≠ l2) of it. Exit code 0 when every model check holds, 1 when one fails; a differing
printed term is a finding, not a failure.
"""

from __future__ import annotations

import math
import sys

import click

from vatc.cli.options import load, scenario_argument
from vatc.cli.render import echo_json, text_table
from vatc.errors import VatcInputError
from vatc.validate import integer


def _checks_text(results) -> str:
    rows = []
    for r in results:
        bound = f"{r.comparison} {r.tolerance:.1e}" if r.tolerance else f"{r.comparison} 0"
        rows.append(
            [r.name, r.measured, f"{r.worst:.3e}", bound, "yes" if r.holds else "NO", r.detail]
        )
    return text_table(["check", "measured", "worst", "holds if", "holds", "note"], rows)


def _comparison_text(c) -> str:
    g = math.degrees(c.gravity_angle)
    reading = {0.0: " (hanging)", 180.0: " (upright)"}.get(g, "")
    head = (
        f"Printed vs derived (section 3; docs/errata.md erratum 1): {c.arm}, l1 = {c.l1:g} m, "
        f"l2 = {c.l2:g} m, gravity_direction = {g:g} deg{reading}"
    )
    rows = [
        [
            t.quantity,
            str(t.row),
            t.term,
            t.derived,
            t.printed,
            t.difference,
            "YES" if t.differs else "no",
        ]
        for t in c.terms
    ]
    table = text_table(
        ["", "row", "term", "derived", "printed", "derived - printed", "differs"], rows
    )
    foot = (
        f"{len(c.differing())} of {len(c.terms)} terms differ; split exact to "
        f"{c.decomposition_residual:.1e}, basis fit exact to {c.fit_residual:.1e} "
        f"({c.samples} sample angles)"
    )
    return f"{head}\n{table}\n{foot}"


@click.group()
def model() -> None:
    """Inspect the symbolic manipulator model."""


@model.command()
@scenario_argument
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@click.option(
    "--samples", default="1000", show_default=True, metavar="N", help="Random states per check."
)
@click.option(
    "--seed", default="0", show_default=True, metavar="S", help="Seed of the random states."
)
def check(
    scenario: str | None, overrides: tuple[str, ...], as_json: bool, samples: str, seed: str
) -> None:
    """Check P1, P2 and P5 on the model of SCENARIO, and the printed regressor.

    P1: dM/dt - 2C skew-symmetric (2). P2: M symmetric positive definite (3). P5: the
    identity M v + C(q,w) w + g = Phi theta + Lambda (9), and linearity in theta. Each is
    measured as the worst value over N seeded random states. For the paper's arm (two links,
    absolute angles, theta = [m2]) the printed Phi_d and Lambda of section 3 are compared
    with the derived ones, term by term. Exit 1 if a model check fails.
    """
    from vatc.model import ArmDescription
    from vatc.model.checks import run_checks
    from vatc.model.dynamics import ManipulatorModel
    from vatc.model.printed_regressor import compare_printed, is_paper_form, length_variant

    n_samples = integer(samples, "--samples", low=1, high=10**9)
    seed_value = integer(seed, "--seed", high=2**32 - 1)
    sc = load(scenario, overrides)  # rejects a θ the dynamics are not linear in (P5)
    manipulator = ManipulatorModel(sc.model)
    results = run_checks(manipulator, samples=n_samples, seed=seed_value)
    comparisons = []
    if isinstance(sc.model, ArmDescription) and is_paper_form(sc.model):
        comparisons = [compare_printed(sc.model), compare_printed(length_variant(sc.model))]
    all_hold = all(r.holds for r in results)
    if as_json:
        payload = {
            "scenario": sc.name,
            "source": sc.source,
            "model": sc.model.name,
            "samples": n_samples,
            "seed": seed_value,
            "checks": results,
            "all_hold": all_hold,
            "printed_vs_derived": comparisons or None,
        }
        echo_json(payload)
    else:
        click.echo(
            f"Model checks: scenario {sc.name} ({sc.model.name}, {sc.model.n} links, "
            f"{sc.model.angles} angles, theta = [{', '.join(sc.model.unknown)}]), "
            f"{n_samples} random states, seed {seed_value}"
        )
        click.echo(_checks_text(results))
        for c in comparisons:
            click.echo("")
            click.echo(_comparison_text(c))
        if not comparisons:
            click.echo(
                "\n(no printed regressor to compare: not the paper's two-link arm "
                "with absolute angles and theta = [m2])"
            )
    if not all_hold:
        sys.exit(1)


@model.command()
@scenario_argument
@click.option("--latex", is_flag=True, help="Print LaTeX (bmatrix) instead of text.")
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print JSON: each entry as a Python-evaluable expression (*, **, sin, cos).",
)
def show(scenario: str | None, overrides: tuple[str, ...], latex: bool, as_json: bool) -> None:
    """Print the derived M(q), C(q, q̇), g(q), Φ and Λ of SCENARIO's arm, simplified.

    The model of (1) as vatc derives it from the Lagrangian (C by Christoffel symbols) and
    the split of P5 (9), M v + C(q, w) w + g = Φ(v, w, q) θ + Λ(v, w, q): entries are
    sums of terms in the parameters (θ unknown, θ0 known, by name; known parameters equal
    to 0 are dropped), the joint variables q1, dq1, v1, w1, ... and sin/cos of the angles,
    so they can be checked against a model written by hand.
    """
    from vatc.model import model_of
    from vatc.model.pretty import EXPRESSIONS, matrix, model_expressions

    if latex and as_json:
        raise VatcInputError("--latex/--json", "at most one of them", "both")
    sc = load(scenario, overrides)
    d = sc.model
    m = model_of(d)
    known = dict(zip(d.known_names(), m.theta0.tolist(), strict=True))
    true_theta = dict(zip(d.unknown, m.theta.tolist(), strict=True))
    dropped = [name for name, value in known.items() if value == 0]
    exprs = model_expressions(m)
    style = "plain" if as_json else "latex" if latex else "text"
    entries = {key: matrix(e, style) for key, e in exprs.items()}
    if as_json:
        echo_json(
            {
                "scenario": sc.name,
                "model": d.name,
                "links": d.n,
                "angles": d.angles,
                "gravity": d.gravity,
                "theta": true_theta,
                "theta0": known,
                "dropped": dropped,
                "expressions": {EXPRESSIONS[k]: v for k, v in entries.items()},
            }
        )
        return
    values = ", ".join(f"{k} = {v:g}" for k, v in {**known, **true_theta}.items())
    head = (
        f"Model of scenario {sc.name}: {d.name}, {d.n} links, {d.angles} angles, "
        f"g = {d.gravity:g} m/s²; θ = [{', '.join(d.unknown)}]"
    )
    if latex:
        click.echo(f"% {head}\n% values: {values}")
        if dropped:
            click.echo(f"% dropped (= 0): {', '.join(dropped)}")
        for key, rows in entries.items():
            body = r" \\ ".join(" & ".join(row) for row in rows)
            click.echo(f"{_LATEX_NAMES[key]} = \\begin{{bmatrix}} {body} \\end{{bmatrix}}")
        return
    click.echo(head)
    click.echo(f"values: {values}" + (f" (dropped, = 0: {', '.join(dropped)})" if dropped else ""))
    click.echo("P5 (9): M v + C(q, w) w + g = Φ θ + Λ")
    for key, rows in entries.items():
        click.echo(f"\n{_TEXT_NAMES[key]}:")
        for i, row in enumerate(rows, start=1):
            for j, entry in enumerate(row, start=1):
                index = f"[{i},{j}]" if len(row) > 1 else f"[{i}]"
                click.echo(f"  {index:7s} {entry}")


_LATEX_NAMES = {
    "M": "M(q)",
    "C": r"C(q, \dot{q})",
    "g": "g(q)",
    "Phi": r"\Phi(v, w, q)",
    "Lambda": r"\Lambda(v, w, q)",
}
_TEXT_NAMES = {
    "M": "M(q)",
    "C": "C(q, q̇)",
    "g": "g(q)",
    "Phi": "Φ(v, w, q)",
    "Lambda": "Λ(v, w, q)",
}
