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

from vatc.cli.render import echo_json, text_table
from vatc.errors import VatcInputError


def _positive_int(text: str, field: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise VatcInputError(field, "a positive integer", text) from None
    if value < 1:
        raise VatcInputError(field, "a positive integer", text)
    return value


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
        f"Printed vs derived (section 3; NOTES.md erratum 1): {c.arm}, l1 = {c.l1:g} m, "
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
@click.argument("scenario", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@click.option(
    "--samples", default="1000", show_default=True, metavar="N", help="Random states per check."
)
@click.option(
    "--seed", default="0", show_default=True, metavar="S", help="Seed of the random states."
)
def check(scenario: str | None, as_json: bool, samples: str, seed: str) -> None:
    """Check P1, P2 and P5 on the model of SCENARIO, and the printed regressor.

    P1: dM/dt - 2C skew-symmetric (2). P2: M symmetric positive definite (3). P5: the
    identity M v + C(q,w) w + g = Phi theta + Lambda (9), and linearity in theta. Each is
    measured as the worst value over N seeded random states. For the paper's arm (two links,
    absolute angles, theta = [m2]) the printed Phi_d and Lambda of section 3 are compared
    with the derived ones, term by term. Exit 1 if a model check fails.
    """
    from vatc.model.checks import run_checks
    from vatc.model.dynamics import ManipulatorModel
    from vatc.model.printed_regressor import compare_printed, is_paper_form, length_variant
    from vatc.scenarios import load_scenario

    n_samples = _positive_int(samples, "--samples")
    try:
        seed_value = int(seed)
    except ValueError:
        raise VatcInputError("--seed", "an integer", seed) from None
    if seed_value < 0:
        raise VatcInputError("--seed", "a non-negative integer", seed)
    sc = load_scenario(scenario)  # rejects a θ the dynamics are not linear in (P5)
    manipulator = ManipulatorModel(sc.model)
    results = run_checks(manipulator, samples=n_samples, seed=seed_value)
    comparisons = []
    if is_paper_form(sc.model):
        comparisons = [compare_printed(sc.model), compare_printed(length_variant(sc.model))]
    all_hold = all(r.holds for r in results)
    if as_json:
        payload = {
            "scenario": sc.name,
            "source": sc.source,
            "model": sc.model.name,
            "samples": n_samples,
            "seed": seed_value,
            "checks": [r.to_dict() for r in results],
            "all_hold": all_hold,
            "printed_vs_derived": [c.to_dict() for c in comparisons] or None,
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
