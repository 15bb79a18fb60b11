"""The ``vatc verify`` report: text for the terminal, Markdown for ``--report``, JSON.

Text and Markdown come from one list of blocks (headings, tables, lines), so they say the
same thing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from vatc.verification import VerificationResult, default_rtol
from vatc.verification import certificate_report as cr
from vatc.verification.conditions import FAILS, HOLDS, KEYS, USES
from vatc.verification.constant_table import CONSTANT_SPECS, expanded
from vatc.verification.lyapunov_check import Region
from vatc.verification.report_blocks import Block, Heading, Paragraph, Table, floor_digits, number
from vatc.verification.sampled_data import GRID, SampledLoop


def _g(x: float | None, digits: int = 6) -> str:
    return number(x, digits)


def _vec(xs: Iterable[float]) -> str:
    return "(" + ", ".join(_g(x, 4) for x in xs) + ")"


def _ms(h: float | None, down: bool = False) -> str:
    """A step in ms, 4 significant digits; ``down``: never rounded up (a safe upper limit)."""
    if h is None:
        return "none"
    if not math.isfinite(h):
        return "∞"
    x = h * 1e3
    return f"{_g(floor_digits(x) if down else x, 4)} ms"


def _step_advice(loop: SampledLoop) -> str:
    if loop.max_stable_step is None:
        return "no step is stable for these gains"
    return f"use h ≤ {_ms(loop.max_stable_step, down=True)}"


def sampling_warning(result: VerificationResult) -> str | None:
    """The warning of the verdict when the loop sampled at the scenario's step is unstable."""
    sd = result.sampled_data
    c = None if sd is None else sd.certified
    if c is None or c.stable:  # no check, undecided (no certified loop) or stable
        return None
    return _unstable_warning(c)


def _unstable_warning(c: SampledLoop) -> str:
    rho = _g(c.spectral_radius, 4)
    return (
        f"WARNING: at h = {_ms(c.step)} the sampled loop is unstable (ρ = {rho}"
        f" at m = {_g(c.worst_inertia, 4)}); the FMU controller would diverge; "
        f"{_step_advice(c)} (frozen-inertia linearisation, indicative)"
    )


MARKS = {"holds": "✓", "fails": "✗", "undecided": "?"}
NAMES = {"16": "(16)", "17": "(17)", "18": "(18)", "lambda1": "λ1 > 0", "lambda2": "λ2 > 0"}


def undecided_advice(result: VerificationResult) -> list[str]:
    """For each undecided condition: the range of its margin and what would decide it."""
    c = result.constants
    lines = []
    for key in result.undecided():
        cond = result.conditions[key]
        # η through its inputs, in the table's order (the report lists them so)
        used = [getattr(c, k) for k in expanded(USES[key]) if k != "eta"]
        loose = sorted(used, key=lambda x: -x.gap)
        parts = []
        stopped = [x.symbol for x in used if not x.converged]
        if stopped:
            parts.append(f"{', '.join(stopped)} stopped at the budget: a larger --budget")
        flat = [x for x in loose if x.method_gap > c.rtol]
        if flat:
            parts.append(
                ", ".join(
                    f"{x.symbol} (its norm bound, a flattening, is loose by "
                    f"{100 * x.method_gap:.2g} % at the best q)"
                    for x in flat
                )
                + ": not decided by --rtol"
            )
        worst = ", ".join(f"{x.symbol} {100 * x.gap:.2g} %" for x in loose[:3])
        parts.append(f"a tighter --rtol (now {c.rtol:g}; widest gaps: {worst})")
        lines.append(
            f"{NAMES[key]} is UNDECIDED: its margin lies in [{_g(cond.margin, 6)}, "
            f"{_g(cond.margin_attained, 6)}] (certified constants: {_g(cond.margin, 6)} ≤ 0; "
            f"attained constants: {_g(cond.margin_attained, 6)} > 0). "
            "What would decide it: " + "; ".join(parts) + "."
        )
    return lines


def _not_pd_reason(result: VerificationResult) -> str:
    c16 = result.conditions["16"]
    if not c16.holds:
        return f"not certified: (16) is {c16.status}, so (25) does not give V ≥ 0."
    lam = result.constants.lambda_m
    return (
        f"not certified: the certified lower bound of λm{{M}} is {_g(lam.certified, 6)}, not "
        "positive (a larger --budget would give one), so (25) does not give V ≥ 0."
    )


def verdict(result: VerificationResult) -> str:
    """One line: holds / fails / undecided, and what the Lyapunov checks found."""
    name = result.scenario.name
    status = result.status
    if status == HOLDS:
        head = f"VERDICT: {name}: every condition holds — the theorem applies to these gains"
    elif status == FAILS:
        failed = ", ".join(NAMES[k] for k in result.failed())
        head = (
            f"VERDICT: {name}: the theorem's conditions FAIL ({failed}, with the attained "
            "constants too) — the theorem does not cover these gains"
        )
    else:
        open_ = ", ".join(NAMES[k] for k in result.undecided())
        head = (
            f"VERDICT: {name}: UNDECIDED ({open_}: true with the attained constants, not "
            "with the certified bounds) — tighter bounds would decide it"
        )
    if result.lyapunov:
        p, h = result.lyapunov["printed"], result.lyapunov["halved"]
        head += (
            f"; (32) with the printed V: {'counterexample' if p.counterexample else 'none found'}"
            f", with the halved V: {'counterexample' if h.counterexample else 'none found'}"
        )
    for phrase in (
        cr.decrease_phrase(result.decrease),
        cr.h_star_phrase(result.sampled_certificate),
    ):
        if phrase:
            head += "; " + phrase
    warning = sampling_warning(result)
    if warning:
        head += "; " + warning
    sd = result.sampled_data
    if sd is not None and sd.stable is None:
        head += "; sampled-data check UNDECIDED: " + str(sd.note)
    return head


# one section of the report: its blocks for a result (with_suggestion: the --suggest parts)
Section = Callable[[VerificationResult, bool], list[Block]]


def _sampled_row(label: str, loop: SampledLoop, which: str) -> list[str]:
    lo, hi = loop.inertia_range
    return [
        label,
        f"[{_g(lo, 7)}, {_g(hi, 7)}] ({which})",
        _g(loop.spectral_radius, 7),
        _g(loop.worst_inertia, 7),
        "✓" if loop.stable else "✗",
        _ms(loop.max_stable_step, down=True),
    ]


def _region(result: VerificationResult) -> Region:
    """The operating region of the Lyapunov check (set whenever ``result.lyapunov`` is)."""
    if result.region is None:
        raise ValueError(f"{result.scenario.name}: a Lyapunov check without its region")
    return result.region


METHOD_TEXTS = {
    "exact": "Method exact: over q and the unit vectors (squared norms).",
    "q-box": "Method q-box: over q only, the norms over the unit vectors bounded in closed "
    "form (eigenvalue enclosures, flattenings of the tensors).",
    "closed form": "Method closed form (planar arm, absolute angles): M_ij = H_ij cos(q_i − q_j) "
    "with H = M(0) and g_i = γ_i sin(q_i − φ_g) make λm, λM = λ(H), c1, c2 from the entries "
    "of H and cg = max|γ_i| exact (docs/verification.md).",
    "verified PD": "Method verified PD (λm, λM of URDF arms): M(q) is a trigonometric "
    "polynomial of degree ≤ 2 per joint, recovered exactly from 5 samples per joint; on each "
    "box of q, M(q) − λI (λI − M(q)) is proven positive definite at the vertices of its "
    "expansion about the centre, remainder included, by a Cholesky factor and Rump's "
    "perturbation bound, at a relative tolerance no finer than its own floor (shown beside "
    "the run's).",
    "closed form, z-search": "αM = sup over unit z of σmax((z_i − z_j) H_ij): a branch and "
    "bound over cones of that one unit vector (convexity: values at vertices bound it).",
}


def _title_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    s = result.scenario
    return [
        Heading(f"vatc verify: {s.name}", level=1),
        Paragraph(
            f"kp = {_g(s.kp)}, kv = {_g(s.kv)}, α = {_g(s.alpha)}, Γ = {_vec(s.gamma)}, "
            f"γ̄ = {_g(s.gamma_bar)} rad/s, horizon {_g(s.horizon)} s, "
            f"{s.lambda_schedule.describe()}"
        ),
    ]


def _constants_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """The constants of P2–P4, A.1 and η: one row each (:data:`.CONSTANT_SPECS`' order)."""
    c = result.constants
    rows = [
        [
            item.symbol,
            _g(item.certified, 7),
            "≤ inf" if item.kind == "lower" else "≥ sup",
            _g(item.attained, 7),
            f"{100 * item.gap:.3f} %",
            "yes" if item.converged else "NO (budget)",
            item.method,
            str(item.boxes) if item.boxes else "–",
        ]
        for item in c.items()
    ]
    budget = c.budget.describe() if c.budget is not None else "default"
    # a method's own tolerance (verified PD's floor), where it is not the run's
    own = [f"{x.symbol}: {x.rtol:g}" for x in c.items() if x.rtol not in (None, c.rtol)]
    tolerance = f"{c.rtol:g}" + (f" ({', '.join(own)})" if own else "")
    used = {item.method for item in c.items()}
    methods = " ".join(text for method, text in METHOD_TEXTS.items() if method in used)
    return [
        Heading("Constants (P2–P4, A.1, η)"),
        Table(
            ["constant", "certified", "", "attained", "gap", "converged", "method", "boxes"], rows
        ),
        Paragraph(
            f"certified: interval branch and bound over the model's CasADi expressions, "
            f"q ∈ [−π, π]^{result.scenario.model.n}, relative tolerance {tolerance}, budget "
            f"{budget}. {methods} attained: the model's expression evaluated (interval "
            "arithmetic) at a point found by the method (polished by IPOPT for exact and "
            "q-box). A constant that did not converge keeps a valid bound, only a wider gap."
        ),
    ]


def _conditions_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """(16)–(18), λ1 > 0, λ2 > 0 with both margins, which forms hold, what would decide."""
    rows = []
    for key in KEYS:
        cond = result.conditions[key]
        rows.append(
            [
                key,
                cond.label,
                _g(cond.lhs, 7),
                _g(cond.rhs, 7),
                _g(cond.margin, 7),
                _g(cond.margin_attained, 7),
                f"{MARKS[cond.status]} {cond.status}",
            ]
        )
    out: list[Block] = [
        Heading("Conditions"),
        Table(["", "condition", "lhs", "rhs", "margin", "margin (attained)", ""], rows),
        Paragraph(
            "lhs, rhs, margin: with the certified bounds (the conservative ends); margin "
            "(attained): with the attained values. holds: margin > 0; fails: margin (attained) "
            "≤ 0, a real counterexample; undecided: in between."
        ),
    ]
    out += [Paragraph(line) for line in result.forms()]
    out += [Paragraph(line) for line in undecided_advice(result)]
    return out


def _synthesis_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """The smallest gains for α (synthesis), the α range, their sampled stability (--suggest)."""
    if not with_suggestion:
        return []
    sg = result.suggestion
    out: list[Block] = [
        Heading("Gain synthesis"),
        Paragraph(
            f"For α = {_g(sg.alpha)}: (16), λ1 > 0, λ2 > 0 hold exactly when "
            f"kp > {_g(sg.kp_min, 8)} and kv > {_g(sg.kv_min, 8)} ((16) follows from "
            "λ1 > 0), so the smallest gains are smallest in kp and in kv at once: "
            f"suggested kp = {_g(sg.kp, 8)}, kv = {_g(sg.kv, 8)} (next 4-digit numbers)."
        ),
    ]
    kp, kv = sg.alpha_range_gains
    if sg.alpha_range:
        lo, hi = sg.alpha_range
        text = f"For kp = {_g(kp)}, kv = {_g(kv)}: α ∈ ({_g(lo)}, {_g(hi)}) satisfies them."
    else:
        text = f"For kp = {_g(kp)}, kv = {_g(kv)}: no α > 0 satisfies them."
    out.append(Paragraph(text))
    sgl = result.sampled_data.suggested if result.sampled_data else None
    if sgl is not None:
        rho = _g(sgl.spectral_radius, 4)
        state = f"stable (ρ = {rho})" if sgl.stable else f"UNSTABLE (ρ = {rho})"
        out.append(
            Paragraph(
                f"Sampled at h = {_ms(sgl.step)} (the FMU step) the suggested gains are "
                f"{state}: the largest stable step for them is "
                f"{_ms(sgl.max_stable_step, down=True)} (section Sampled-data "
                "implementation; indicative)."
            )
        )
    return out + _deployable_lines(result) + cr.suggestion_lines(result)


def _deployable_lines(result: VerificationResult) -> list[Block]:
    """--suggest at the step: the smallest gains that also pass the sampled-data check, or
    the constraints that clash, with numbers, and the longest step that has gains."""
    dep = result.suggestion.deployable
    if dep is None:
        return []
    h = _ms(dep.step)
    if dep.note:
        return [Paragraph(f"Gains for the controller sampled at h = {h}: UNDECIDED: {dep.note}.")]
    out: list[Block] = []
    g, lng = dep.gains, dep.longest
    if g is not None:
        kv_max, kp_max = dep.limits(g.kv)
        out.append(
            Paragraph(
                f"Gains for the controller sampled at h = {h} (the FMU step): "
                f"α = {_g(g.alpha, 4)}, kp = {_g(g.kp, 8)}, kv = {_g(g.kv, 8)}. "
                "They satisfy (16)–(18), λ1 > 0, "
                f"λ2 > 0 (kp > {_g(g.kp_infimum, 8)}, kv > {_g(g.kv_infimum, 8)} at this α) "
                f"and the sampled-data check (kv < 2λm/h = {_g(kv_max, 6)}, kp < 2kv/h = "
                f"{_g(kp_max, 6)}; stable for h < {_ms(g.max_step, down=True)}, ρ = "
                f"{_g(dep.loop.spectral_radius if dep.loop else None, 6)} at {h}). Smallest: "
                "the least kp + kv over α, stable up to h/0.9 where such gains exist "
                "(docs/verification.md, Gain synthesis)."
            )
        )
    else:
        out.append(
            Paragraph(
                f"No gains of the family (kp, kv, α; Γ enters neither check) satisfy the "
                f"conditions and the sampled-data check at h = {h}: "
                + "; ".join(c.text() for c in dep.clashes)
                + "."
            )
        )
    if lng is not None:
        out.append(
            Paragraph(
                f"Longest step at which some gains of the family pass: h_max = "
                f"{_ms(lng.max_step, down=True)} (α = {_g(lng.alpha, 4)}, kp = {_g(lng.kp, 6)}, "
                f"kv = {_g(lng.kv, 6)}: on both limits there; any step below it has gains)."
            )
        )
    return out


def _lyapunov_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """V of (24): positive definiteness by (25), the search for counterexamples to (32)."""
    if not result.lyapunov:
        return []
    r = _region(result)
    pos = result.positive_definite_certified
    rows = []
    for form, fr in result.lyapunov.items():
        w = fr.worst
        rows.append(
            [
                form,
                _g(fr.v_min_ratio, 5) + (" ✓" if fr.v_min_ratio > 0 else " ✗ (V < 0 found)"),
                "COUNTEREXAMPLE" if fr.counterexample else "none found",
                f"q̃={_vec(w.e)} q̃̇={_vec(w.de)} θ̃={_vec(w.theta_tilde)} t={_g(w.t, 4)}",
                _g(w.vdot, 6),
                _g(w.bound, 6),
                _g(w.violation, 4),
                _g(fr.normalised_slack, 4),
            ]
        )
    header = [
        "V",
        "min V/‖x‖²",
        "(32)",
        "worst point",
        "V̇",
        "bound",
        "V̇ − bound",
        "max (V̇ − bound)/‖(q̃, q̃̇)‖²",
    ]
    return [
        Heading("Lyapunov function (24)"),
        Paragraph(
            f"Region: q̃ ∈ [−{_g(r.e_max)}, {_g(r.e_max)}]^{result.scenario.model.n} rad, "
            f"‖q̇‖ ≤ γ̄ = {_g(r.gamma_bar)} rad/s, θ̃ ∈ ±{_vec(r.theta_max)}, "
            f"t ∈ [0, {_g(r.horizon)}] s; V̇ exact (CasADi) along the closed loop (11), (28), "
            "(1); sampling plus IPOPT (finds counterexamples, cannot prove their absence)."
        ),
        Paragraph(
            "Positive definiteness: "
            + (
                "certified by (16) via (25) (λm{M} > 0, kp + α kv > α² λM{M})."
                if pos
                else _not_pd_reason(result)
            )
        ),
        Table(header, rows),
        Paragraph(
            f"{result.lyapunov['halved'].samples} samples per form; the last column is "
            "over the samples only (≤ 0: room left by (32); > 0: violated). "
            "The λ-terms of (32) "
            "are those of the halved V (docs/errata.md erratum 2); for the printed V its own "
            "(doubled) λ-terms are used."
        ),
    ]


def _invariance_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """V(t) along the reference run against the proof's bound W(t), and A2 there."""
    inv = result.invariance
    if inv is None:
        return []
    if inv.premises_hold:
        claim = f"premises hold (λ1, λ2 > 0): V(t) ≤ W(t) with μ1 = {_g(inv.mu1, 4)} — " + (
            "holds over the whole run"
            if inv.first_bound_violation is None
            else f"VIOLATED first at t = {_g(inv.first_bound_violation, 5)} s"
        )
    else:
        claim = (
            "premises fail (λ1 > 0 or λ2 > 0 does not hold): the proof gives no bound; "
            "observed against V(0) + ∫r (the μ = 0 bound): "
            + (
                "within it"
                if inv.first_bound_violation is None
                else f"exceeded first at t = {_g(inv.first_bound_violation, 5)} s"
            )
        )
    rows = [
        ["V(0)", _g(inv.v0)],
        ["max V(t)", _g(inv.v_max)],
        ["V(end)", _g(inv.v_final)],
        ["bound W(end)", _g(inv.bound_final)],
        ["first increase of V", _g(inv.first_increase) + (" s" if inv.first_increase else "")],
        ["max ‖q̇(t)‖", f"{_g(inv.dq_max)} rad/s (γ̄ = {_g(inv.gamma_bar)})"],
        [
            "A2 (‖q̇‖ ≤ γ̄)",
            "holds over the run"
            if inv.first_a2_violation is None
            else f"violated first at t = {_g(inv.first_a2_violation, 5)} s",
        ],
        [
            "run",
            f"{inv.samples} samples, {_g(inv.simulated)} s simulated"
            + (f", diverged at {_g(inv.diverged_at)} s" if inv.diverged_at is not None else ""),
        ],
    ]
    return [
        Heading("Invariance along the run (halved V, reference simulation)"),
        Paragraph(claim),
        Table(["quantity", "value"], rows),
    ]


def _sampled_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    """The held-τ loop at the FMU step (:mod:`.sampled_data`): ρ, the largest stable step."""
    sd = result.sampled_data
    if sd is None:
        return []
    c = sd.certified or sd.attained
    gains = "" if c is None else f"kp = {_g(c.kp)}, kv = {_g(c.kv)}"  # no rows without c
    h = _ms(result.scenario.step)
    out: list[Block] = [
        Heading("Sampled-data implementation (FMU step h)"),
        Paragraph(
            f"The controller FMU samples q, q̇ every h = {h} (the scenario's step) and holds τ "
            "in between. Model: in each eigen-direction of M(q), modal inertia m ∈ "
            "[λm{M}, λM{M}], ë = u/m with u = −kp e − kv ė held over the step (exact ZOH "
            "discretisation); ρ = spectral radius of the 2×2 closed-loop matrix, worst over m "
            f"({GRID}-point log grid and both ends); largest stable step by bisection on h. "
            "An indicative linearisation (frozen M; Coriolis, gravity and adaptation ignored), "
            "not a certificate."
        ),
    ]
    rows = []
    if sd.certified is not None:
        rows.append(_sampled_row(gains, sd.certified, "certified"))
    if sd.attained is not None:
        rows.append(_sampled_row(gains, sd.attained, "attained"))
    if with_suggestion and sd.suggested is not None:
        sg = sd.suggested
        rows.append(_sampled_row(f"suggested kp = {_g(sg.kp)}, kv = {_g(sg.kv)}", sg, "certified"))
    if rows:
        header = ["gains", "m range", f"ρ at h = {h}", "worst m", "ρ < 1", "largest stable h"]
        out.append(Table(header, rows))
    cc = sd.certified  # sd.stable is None without it, else cc.stable
    if cc is None:
        out.append(Paragraph(f"UNDECIDED on the certified range: {sd.note}."))
    elif cc.stable:
        out.append(
            Paragraph(
                f"At h = {h} the sampled loop is stable (ρ = {_g(cc.spectral_radius, 7)} < 1); "
                f"stable for h ≤ {_ms(cc.max_stable_step, down=True)}."
            )
        )
    else:
        out.append(Paragraph(_unstable_warning(cc)))
    return out


def _verdict_section(result: VerificationResult, with_suggestion: bool) -> list[Block]:
    return [Paragraph(verdict(result))]


# the report's sections in order: a new check adds its section function here, once
SECTIONS: tuple[Section, ...] = (
    _title_section,
    _constants_section,
    _conditions_section,
    _synthesis_section,
    _lyapunov_section,
    cr.decrease_section,
    _invariance_section,
    _sampled_section,
    cr.sampling_section,
    _verdict_section,
)


def blocks(result: VerificationResult, *, with_suggestion: bool = False) -> list[Block]:
    """The report as typed blocks, section by section (:data:`SECTIONS`)."""
    return [block for section in SECTIONS for block in section(result, with_suggestion)]


def to_text(result: VerificationResult, *, with_suggestion: bool = False) -> str:
    lines = [
        line for b in blocks(result, with_suggestion=with_suggestion) for line in b.text_lines()
    ]
    return "\n".join(lines).lstrip("\n") + "\n"


def to_markdown(result: VerificationResult, *, with_suggestion: bool = False) -> str:
    lines = [
        line for b in blocks(result, with_suggestion=with_suggestion) for line in b.markdown_lines()
    ]
    return "\n".join(lines).strip("\n") + "\n"


def _constants_json(result: VerificationResult) -> dict[str, dict]:
    """The constants' JSON sections, each constant under its (section, key) of the table."""
    sections: dict[str, dict] = {}
    for spec in CONSTANT_SPECS:
        section, key = spec.json_key
        sections.setdefault(section, {})[key] = getattr(result.constants, spec.name).to_json()
    return sections


def to_json(result: VerificationResult) -> dict:
    """The JSON document of ``vatc verify --json``."""
    c = result.constants
    doc = {
        "scenario": result.scenario.name,
        "gains": {
            "kp": result.scenario.kp,
            "kv": result.scenario.kv,
            "alpha": result.scenario.alpha,
            "gamma": list(result.scenario.gamma),
            "gamma_bar": result.scenario.gamma_bar,
        },
        **_constants_json(result),
        "branch_and_bound": {
            "rtol": c.rtol,
            "default_rtol": default_rtol(result.scenario.model),
            "budget": None if c.budget is None else c.budget.to_json(),
            "converged": c.converged,
        },
        "conditions": {k: result.conditions[k].to_json() for k in KEYS},
        "forms": result.forms(),
        "suggestion": result.suggestion.to_json(),
        "lyapunov": None,
        "invariance": None if result.invariance is None else result.invariance.to_json(),
        "sampled_data": None if result.sampled_data is None else result.sampled_data.to_json(),
        "certificates": cr.to_json(result),
        "status": result.status,
        "holds": result.holds,
        "undecided": result.undecided(),
        "verdict": verdict(result),
        "timings": result.timings,
    }
    if result.lyapunov is not None:
        doc["lyapunov"] = {
            "region": _region(result).to_json(),
            "positive_definite_certified": bool(result.positive_definite_certified),
            **{form: fr.to_json() for form, fr in result.lyapunov.items()},
        }
    return doc
