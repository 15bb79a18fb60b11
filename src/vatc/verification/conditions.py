"""The theorem's conditions (16)–(18) as printed, and λ1 > 0, λ2 > 0 as the proof needs them.

- (16): (kp + α kv) I > α² M, checked as kp + α kv > α² λM{M}.
- (17) as printed: kv > α λM − c1‖q̇_d‖ − ½[η + α c1(‖q̇_d‖ + γ̄)].
- (18) as printed: kp > η − (1/(2α))[η + α c1(‖q̇_d‖ + γ̄)].
- λ1 > 0 (defined after (32)): λ1 = kv − α λM − c1‖q̇_d‖ − ½[η + α c1(‖q̇_d‖ + γ̄)], i.e. (17)
  with the signs the proof derives (docs/errata.md, erratum 3).
- λ2 > 0: λ2 = α(kp − η) − ½[η + α c1(‖q̇_d‖ + γ̄)], i.e. kp > η + (1/(2α))[...].

Each side is evaluated in interval arithmetic with every constant in [attained, certified]
(both are proven: the attained value is the function at a point, the certified one a bound on
its sup), so the true lhs − rhs lies in [lhs_lower − rhs_upper, lhs_upper − rhs_lower]. Three
answers, never two:

- *holds*: lhs_lower > rhs_upper — for every value the constants can take;
- *fails*: lhs_upper ≤ rhs_lower — even with the attained values, which the true constants
  reach, the condition is false: a real counterexample;
- *undecided*: neither — it holds with the attained values and fails with the certified
  ones. Only tighter bounds decide it (a smaller ``--rtol``, a larger ``--budget``).

For (16), λ1 and λ2 every constant enters with a positive sign, so the conservative side is
the condition at the certified values and the optimistic one at the attained values. The
printed (17), (18) subtract c1 and η, so there the sides swap for those constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vatc.scenarios import Scenario
from vatc.verification import intervals as iv
from vatc.verification.constant_table import CONDITION_KEYS
from vatc.verification.constants import Constants

KEYS = CONDITION_KEYS
HOLDS, FAILS, UNDECIDED = "holds", "fails", "undecided"
# the constants each condition uses (η through αM, c2, cg, sup‖q̇_d‖, sup‖q̈_d‖)
USES = {
    "16": ("lambda_M",),
    "17": ("lambda_M", "c1", "dqd", "eta"),
    "18": ("c1", "dqd", "eta"),
    "lambda1": ("lambda_M", "c1", "dqd", "eta"),
    "lambda2": ("c1", "dqd", "eta"),
}


@dataclass
class Condition:
    """One condition lhs > rhs: conservative ends (lhs, rhs), optimistic ends, the answer.

    ``margin`` = lhs − rhs at the conservative ends (> 0: holds); ``margin_attained`` at the
    optimistic ends (≤ 0: fails). The true margin lies between them.
    """

    key: str
    label: str
    lhs: float
    rhs: float
    lhs_attained: float
    rhs_attained: float
    status: str

    @property
    def holds(self) -> bool:
        return self.status == HOLDS

    @property
    def margin(self) -> float:
        return self.lhs - self.rhs

    @property
    def margin_attained(self) -> float:
        return self.lhs_attained - self.rhs_attained

    def to_json(self) -> dict:
        return {
            "lhs": self.lhs,
            "rhs": self.rhs,
            "margin": self.margin,
            "margin_attained": self.margin_attained,
            "status": self.status,
            "holds": self.holds,
            "label": self.label,
        }


def _c(constants: Constants, name: str) -> iv.Interval:
    lo, hi = constants.interval(name)
    return iv.point(lo)[0], iv.point(hi)[1]


def enclosures(constants: Constants) -> tuple[iv.Interval, ...]:
    """Enclosures of λM{M}, c1, sup‖q̇_d‖ and η."""
    return tuple(_c(constants, k) for k in ("lambda_M", "c1", "dqd", "eta"))


def common_bracket(constants: Constants, alpha: iv.Interval, gamma_bar: float) -> iv.Interval:
    """η + α c1 (‖q̇_d‖ + γ̄), the common bracket of (17), (18), λ1 and λ2."""
    c1, eta, v = _c(constants, "c1"), _c(constants, "eta"), _c(constants, "dqd")
    return iv.add(eta, iv.mul(iv.mul(alpha, c1), iv.add(v, iv.point(gamma_bar))))


def lambda_terms(
    constants: Constants, kp: float, kv: float, alpha: float, gamma_bar: float
) -> tuple[iv.Interval, iv.Interval]:
    """(λ1, λ2) of (32) as intervals over the constants' enclosures."""
    a = iv.point(alpha)
    lam_m, c1, v, eta = enclosures(constants)
    half_bracket = iv.mul(iv.point(0.5), common_bracket(constants, a, gamma_bar))
    lam1 = iv.sub(iv.sub(iv.sub(iv.point(kv), iv.mul(a, lam_m)), iv.mul(c1, v)), half_bracket)
    lam2 = iv.sub(iv.mul(a, iv.sub(iv.point(kp), eta)), half_bracket)
    return lam1, lam2


def check_conditions(scenario: Scenario, constants: Constants) -> dict[str, Condition]:
    """Conditions (16), (17), (18), λ1 > 0, λ2 > 0 for the scenario's kp, kv, α, γ̄."""
    kp, kv, alpha, gbar = scenario.kp, scenario.kv, scenario.alpha, scenario.gamma_bar
    a = iv.point(alpha)
    lam_m, c1, v, eta = enclosures(constants)
    bracket = common_bracket(constants, a, gbar)
    out = {}
    lhs16 = iv.add(iv.point(kp), iv.mul(a, iv.point(kv)))
    rhs16 = iv.mul(iv.sq(a), lam_m)
    out["16"] = _make("16", "(kp + α kv) > α² λM{M}", lhs16, rhs16)
    rhs17 = iv.sub(iv.sub(iv.mul(a, lam_m), iv.mul(c1, v)), iv.mul(iv.point(0.5), bracket))
    out["17"] = _make(
        "17", "kv > α λM − c1‖q̇d‖ − ½[η + α c1(‖q̇d‖ + γ̄)]  (printed)", iv.point(kv), rhs17
    )
    rhs18 = iv.sub(eta, iv.div(bracket, iv.mul(iv.point(2.0), a)))
    out["18"] = _make("18", "kp > η − [η + α c1(‖q̇d‖ + γ̄)]/(2α)  (printed)", iv.point(kp), rhs18)
    lam1, lam2 = lambda_terms(constants, kp, kv, alpha, gbar)
    zero = iv.point(0.0)
    out["lambda1"] = _make(
        "lambda1", "λ1 = kv − α λM − c1‖q̇d‖ − ½[η + α c1(‖q̇d‖ + γ̄)] > 0", lam1, zero
    )
    out["lambda2"] = _make("lambda2", "λ2 = α(kp − η) − ½[η + α c1(‖q̇d‖ + γ̄)] > 0", lam2, zero)
    return out


def _make(key: str, label: str, lhs: iv.Interval, rhs: iv.Interval) -> Condition:
    lo, hi = float(lhs[0]), float(rhs[1])
    best_lhs, best_rhs = float(lhs[1]), float(rhs[0])
    if lo > hi:
        status = HOLDS
    elif not best_lhs > best_rhs:  # also when a bound is nan: never "holds" on nan
        status = FAILS if np.isfinite([best_lhs, best_rhs]).all() else UNDECIDED
    else:
        status = UNDECIDED
    return Condition(
        key=key,
        label=label,
        lhs=lo,
        rhs=hi,
        lhs_attained=best_lhs,
        rhs_attained=best_rhs,
        status=status,
    )


def overall(conditions: dict[str, Condition]) -> str:
    """The verdict: fails if one fails, else undecided if one is, else holds."""
    states = {c.status for c in conditions.values()}
    if FAILS in states:
        return FAILS
    return UNDECIDED if UNDECIDED in states else HOLDS


def forms_summary(conditions: dict[str, Condition]) -> list[str]:
    """Which form of (17) and (18) holds: as printed, or as the proof needs (λ1, λ2 > 0)."""

    def word(c: Condition) -> str:
        return c.status

    return [
        f"(17) as printed {word(conditions['17'])}; (17) as the proof needs it "
        f"(λ1 > 0, + signs) {word(conditions['lambda1'])}",
        f"(18) as printed {word(conditions['18'])}; (18) as the proof needs it "
        f"(λ2 > 0, + sign) {word(conditions['lambda2'])}",
    ]
