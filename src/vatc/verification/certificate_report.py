"""Report blocks of the two certificates: the sampling period h* and the decrease (32).

Every answer carries its label, *certified*, *indicative* or *counterexample*, in the text,
the Markdown (the same blocks) and the JSON (``label`` keys). Kept apart from ``report.py``
so the report's layout and these figures change independently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vatc.verification.report_blocks import Block, Heading, Paragraph, Table, floor_digits, number

if TYPE_CHECKING:
    from vatc.verification import VerificationResult
    from vatc.verification.decrease_certificate import DecreaseCertificate
    from vatc.verification.sampled_certified import SampledCertificate

OBSERVED_HINT = "python benchmarks/bisect_cosim_step.py SCENARIO (docs/verification.md)"


def _g(x: float | None, digits: int = 4) -> str:
    return number(x, digits)


def _time(h: float | None) -> str:
    """A step in µs below 0.1 ms, else in ms; 4 significant digits, never rounded up."""
    if h is None:
        return "none"
    scale, unit = (1e6, "µs") if h < 1e-4 else (1e3, "ms")
    return f"{floor_digits(h * scale):.4g} {unit}"


def h_star_phrase(cert: SampledCertificate | None) -> str:
    """A few words for the verdict: the certified h* or why there is none."""
    if cert is None:
        return ""
    if cert.h_star is None:
        return "sampling period: no certified h* (undecided)"
    covered = "covers" if cert.covers_step else "does not cover"
    return f"certified h* = {_time(cert.h_star)} ({covered} the step {_time(cert.step)})"


def decrease_phrase(dec: DecreaseCertificate | None) -> str:
    if dec is None:
        return ""
    if dec.status == "proved":
        return "certified decrease (32) for the halved V: proved on the region"
    if dec.status == "counterexample":
        return "certified decrease (32) for the halved V: counterexample"
    core = " (proved on the core)" if dec.core_margin is not None else ""
    return f"decrease (32) for the halved V: undecided at the budget{core}"


def sampling_section(result: VerificationResult, with_suggestion: bool = False) -> list[Block]:
    """The section "Certified sampling period h*" (a :data:`.report.Section`)."""
    cert = result.sampled_certificate
    if cert is None:
        return []
    sd = result.sampled_data
    lin = None if sd is None or sd.certified is None else sd.certified.max_stable_step
    out: list[Block] = [
        Heading("Certified sampling period h* (τ held, θ̂ by (28) from the sampled inputs)"),
        Paragraph(
            "certified: along the sampled loop V̇ ≤ −½W + ½λ(t)dᵀΓ⁻¹d + r(h) with "
            'W = λ1‖q̃̇‖² + λ2‖q̃‖², r(h) = A h² + B h (docs/verification.md, "Certified '
            'sampling period"); for h ≤ h*, V(t) ≤ c0 + r(h)·t ≤ c on [0, horizon] and the '
            "mean of ‖(q̃, q̃̇)‖² over [0, t] is ≤ (2c0/t + 2r(h))/min(λ1, λ2). "
            f"Scope: {cert.note}.",
        ),
    ]
    rows = [
        ["h*", _time(cert.h_star), "certified" if cert.h_star is not None else "undecided"],
        ["largest stable h, linearised", _time(lin), "indicative"],
        ["largest h at which the co-simulation converges", OBSERVED_HINT, "measured"],
    ]
    out.append(Table(["sampling period", "value", "label"], rows))
    lv = cert.level
    if lv is not None and cert.sups is not None:
        k, sp = cert.inputs, cert.sups
        fig = [
            ["λ1, λ2 (certified lower bounds)", f"{_g(cert.lam1, 7)}, {_g(cert.lam2, 7)}"],
            ["σ = √(1/λ1 + α²/λ2)", _g(cert.sigma, 7)],
            ["V(0), ∫₀ᵀλ", f"{_g(cert.v0, 7)}, {_g(cert.lambda_integral, 7)}"],
            ["c0 = V(0) + ½dᵀΓ⁻¹d ∫λ", _g(cert.c0, 7)],
            ["ε, c = (1 + ε)c0", f"{_g(lv.epsilon)}, {_g(lv.c, 7)}"],
            ["kp + αkv − α²λM", _g(k["pd16"], 7)],
            ["ē = √(2c/(kp + αkv − α²λM)), ϑ̄ = √(2c·max Γ)",
             f"{_g(lv.e_bar, 7)}, {_g(lv.theta_bar, 7)}"],
            ["sup‖τ_d‖, sup‖τ̇_d‖, sup‖Φ_d‖_F, sup‖Φ̇_d‖_F, sup‖g‖", ", ".join(
                _g(x, 7) for x in (sp.tau_d, sp.dtau_d, sp.phi_d, sp.dphi_d, sp.g_bar))],
            ["τ̄ = sup‖τ_d‖ + Φ̄ϑ̄ + kp ē + kv v̄ (v̄ = γ̄ + sup‖q̇_d‖)", _g(lv.tau_bar, 7)],
            ["Q̈ = (τ̄ + c1γ̄² + ḡ)/λm", _g(lv.ddq_bar, 7)],
            ["D̄ ≥ sup‖dτ/dt‖", _g(lv.dtau_bar, 7)],
            ["A = ½(σD̄)² + ½αϑ̄Φ̄Q̈, B = ϑ̄Φ̄Q̈", f"{_g(lv.quad, 7)}, {_g(lv.lin, 7)}"],
            ["h*: A h² + B h = ε c0 / T", _time(cert.h_star)],
        ]  # fmt: skip
        out.append(Table(["figure", "value"], fig))
    if cert.h_star is None:
        out.append(Paragraph(f"UNDECIDED: {cert.note}."))
    elif cert.covers_step:
        out.append(
            Paragraph(
                f"certified at h = {_time(cert.step)} (the scenario's step ≤ h*): r(h) = "
                f"{_g(lv.r(cert.step) if lv else None)}, V(T) ≤ "
                f"{_g(cert.v_bound(cert.step, cert.inputs['horizon']), 7)}, mean-square radius "
                f"ρ(h) = {_g(cert.radius(cert.step))}.",
            )
        )
    else:
        ratio = cert.step / cert.h_star
        out.append(
            Paragraph(
                f"not certified at h = {_time(cert.step)} (the scenario's step): it is "
                f"{_g(ratio, 3)}× h*. At h = h*, r = {_g(lv.r(cert.h_star) if lv else None)} "
                f"and the mean-square radius is ρ(h*) = {_g(cert.radius(cert.h_star))}; "
                "ρ(h) → 0 as h → 0.",
            )
        )
    return out


def suggestion_lines(result: VerificationResult) -> list[Block]:
    """--suggest with h: aim at "certified at h = 1 ms" and say, with numbers, where not."""
    out: list[Block] = []
    sug, fam = result.suggested_certificate, result.family
    if sug is not None:
        out.append(
            Paragraph(
                f"Certified sampling period of the suggested gains: {_time(sug.h_star)}"
                + ("" if sug.h_star is not None else f" ({sug.note})")
                + ".",
            )
        )
    if fam is not None:
        if fam.h_star >= 1e-3:
            text = (
                f"certified at h = 1 ms: kp = {_g(fam.kp, 6)}, kv = {_g(fam.kv, 6)}, "
                f"α = {_g(fam.alpha)} have h* ≥ 1 ms."
            )
        elif not fam.h_star > 0:  # no gain set had its premises (e.g. an unbounded λM)
            text = (
                f"Certified at h = 1 ms is not possible: none of the {fam.grid} gain sets "
                "tried has a certified h* (their premises, λ1, λ2 > 0 and (16) with finite "
                "certified constants, fail)."
            )
        else:
            text = (
                "Certified at h = 1 ms is not possible in this family: over "
                f"{fam.grid} gain sets (α from 0.25 to 64, kp and kv from 1.001 to 30 times "
                "their infima) the largest certified h* is "
                f"{_time(fam.h_star)} (α = {_g(fam.alpha)}, kp = {_g(fam.kp, 6)}, "
                f"kv = {_g(fam.kv, 6)}), {_g(1e-3 / fam.h_star, 3)}× below 1 ms."
            )
        out.append(Paragraph(text))
    return out


def decrease_section(result: VerificationResult, with_suggestion: bool = False) -> list[Block]:
    """The section "Certified decrease (32)" (a :data:`.report.Section`)."""
    dec = result.decrease
    if dec is None:
        return []
    r = dec.region
    core = r["core"]
    n = len(core) // 2
    out: list[Block] = [
        Heading("Certified decrease (32), halved V (interval branch and bound)"),
        Paragraph(
            f"Region: q̃ ∈ [−{_g(r['e_box'])}, {_g(r['e_box'])}]^{n}, ‖q̇‖ ≤ γ̄ = "
            f"{_g(r['dq_ball'])}, phase t ∈ [{_g(r['phase'][0])}, {_g(r['phase'][1])}] s, every "
            "θ̃ and every λ ≥ 0 (they drop out of V̇ − bound exactly for the halved V: "
            "docs/verification.md). Core by the interval Hessian at z = 0, shell by branch "
            f"and bound ({dec.boxes} boxes, {_g(dec.seconds, 3)} s).",
        ),
    ]
    rows = [
        [
            f"core |q̃_i| ≤ {_g(core[0])}, |q̃̇_i| ≤ {_g(core[n])}",
            "proved" if dec.core_margin is not None else "undecided",
            "certified" if dec.core_margin is not None else "undecided",
            "–" if dec.core_margin is None else f"V̇ − bound ≤ −{_g(dec.core_margin)}‖(q̃, q̃̇)‖²",
        ]
    ]
    if dec.status == "proved":
        shell = [
            "the rest of the region",
            "proved",
            "certified",
            f"V̇ − bound ≤ {_g(dec.shell_max)}",
        ]
    elif dec.status == "counterexample":
        shell = ["the rest of the region", "counterexample", "counterexample", str(dec.point)]
    else:
        left = dec.box_left or {}
        box = " × ".join(
            f"[{_g(a, 3)}, {_g(b, 3)}]"
            for a, b in zip(left.get("lower", []), left.get("upper", []), strict=True)
        )
        shell = [
            "the rest of the region",
            "undecided",
            "undecided",
            f"largest box left (q̃, q̃̇, t): {box}, bound {_g(left.get('bound'))} > 0",
        ]
    rows.append(shell)
    if result.lyapunov is not None:
        p, h = result.lyapunov["printed"], result.lyapunov["halved"]
        rows.append(
            [
                "printed V, sampling + IPOPT",
                "counterexample" if p.counterexample else "none found",
                "counterexample" if p.counterexample else "indicative",
                f"V̇ − bound = {_g(p.worst.violation)} at t = {_g(p.worst.t)}",
            ]
        )
        rows.append(
            [
                "halved V, sampling + IPOPT",
                "counterexample" if h.counterexample else "none found",
                "counterexample" if h.counterexample else "indicative",
                f"max (V̇ − bound)/‖z‖² = {_g(h.normalised_slack)} over the samples",
            ]
        )
    out.append(Table(["part", "answer", "label", "margin"], rows))
    if dec.note:
        out.append(Paragraph(f"{dec.label}: {dec.note}."))
    return out


def to_json(result: VerificationResult) -> dict:
    """The ``certificates`` key of ``vatc verify --json``."""
    cert, dec = result.sampled_certificate, result.decrease
    sd = result.sampled_data
    lin = None if sd is None or sd.certified is None else sd.certified.max_stable_step
    return {
        "sampling_period": None if cert is None else cert.to_json(),
        "linearised_max_step": {"value": lin, "label": "indicative"},
        "suggested_sampling_period": None
        if result.suggested_certificate is None
        else result.suggested_certificate.to_json(),
        "family_best": None if result.family is None else result.family.to_json(),
        "decrease_32": None if dec is None else dec.to_json(),
    }
