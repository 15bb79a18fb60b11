"""Gain synthesis: the smallest kp, kv for a given α, and the range of α for given kp, kv.

With the certified constants (all of which enter (16), λ1 and λ2 with a positive sign):

- λ1 > 0 ⟺ kv > kv* = α λM + c1‖q̇_d‖ + ½[η + α c1(‖q̇_d‖ + γ̄)],
- λ2 > 0 ⟺ kp > kp* = η + [η + α c1(‖q̇_d‖ + γ̄)]/(2α),
- (16) kp + α kv > α² λM follows from λ1 > 0 (α kv > α² λM already).

So for fixed α the admissible gains form the open quadrant {kp > kp*, kv > kv*}: there is one
smallest pair, minimal in kp and in kv at once (no trade-off between them). It is an
infimum, not attained; the suggestion is the next number above it with four significant
digits.

For fixed kp, kv the conditions are, in α > 0: (16) α < (kv + √(kv² + 4 λM kp))/(2 λM);
λ1 > 0: α < (kv − c1‖q̇_d‖ − η/2)/(λM + ½ c1(‖q̇_d‖ + γ̄)); λ2 > 0: kp > η + ½ c1(‖q̇_d‖ + γ̄)
and α > η / (2 (kp − η − ½ c1(‖q̇_d‖ + γ̄))). Their intersection is an open interval or empty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vatc.verification import intervals as iv
from vatc.verification.conditions import common_bracket, enclosures
from vatc.verification.constants import Constants


@dataclass
class Suggestion:
    """Smallest gains for α, and the α range of the given gains (None if there is none)."""

    alpha: float
    kp_min: float
    kv_min: float
    kp: float
    kv: float
    alpha_range: tuple[float, float] | None
    alpha_range_gains: tuple[float, float]  # the (kp, kv) the range is for

    def to_json(self) -> dict:
        return {
            "alpha": self.alpha,
            "kp_infimum": self.kp_min,
            "kv_infimum": self.kv_min,
            "kp": self.kp,
            "kv": self.kv,
            "alpha_range": list(self.alpha_range) if self.alpha_range else None,
            "alpha_range_for": {"kp": self.alpha_range_gains[0], "kv": self.alpha_range_gains[1]},
        }


def round_up(x: float, digits: int = 4) -> float:
    """The smallest number with ``digits`` significant digits strictly above x."""
    if x <= 0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    y = math.ceil(x / scale) * scale
    if y <= x:
        y += scale
    return float(f"{y:.{digits}g}") if float(f"{y:.{digits}g}") > x else y


def _upper(constants: Constants, name: str) -> float:
    return constants.interval(name)[1]


def gain_infima(constants: Constants, alpha: float, gamma_bar: float) -> tuple[float, float]:
    """(kp*, kv*) of the module docstring, rounded upwards.

    The upper ends of the conditions' own enclosures: every constant enters with a positive
    sign (α > 0), so these are the formulas at the certified values.
    """
    lam, c1, v, eta = enclosures(constants)
    a = iv.point(alpha)
    bracket = common_bracket(constants, a, gamma_bar)
    kv = iv.add(iv.add(iv.mul(a, lam), iv.mul(c1, v)), iv.mul(iv.point(0.5), bracket))
    kp = iv.add(eta, iv.div(bracket, iv.mul(iv.point(2.0), a)))
    return float(kp[1]), float(kv[1])


def alpha_range(
    constants: Constants, kp: float, kv: float, gamma_bar: float
) -> tuple[float, float] | None:
    """Open interval of α > 0 for which (16), λ1 > 0 and λ2 > 0 hold, or None."""
    lam, c1, v, eta = (_upper(constants, k) for k in ("lambda_M", "c1", "dqd", "eta"))
    if not all(math.isfinite(x) for x in (lam, c1, v, eta, kp, kv)) or lam <= 0:
        return None  # no usable bounds: no range is claimed
    spread = 0.5 * c1 * (v + gamma_bar)
    a16 = (kv + math.sqrt(kv * kv + 4 * lam * kp)) / (2 * lam)
    num1 = kv - c1 * v - 0.5 * eta
    if num1 <= 0:
        return None
    a1 = num1 / (lam + spread)
    d2 = kp - eta - spread
    if d2 <= 0:
        return None
    a2 = eta / (2 * d2)
    hi = min(a16, a1)
    if a2 >= hi:
        return None
    # shrink inwards by a relative 1e-9 so the endpoints' rounding cannot admit a bad α
    return a2 * (1 + 1e-9), hi * (1 - 1e-9)


def suggest(
    constants: Constants, alpha: float, kp: float, kv: float, gamma_bar: float
) -> Suggestion:
    """The smallest gains for ``alpha`` and the α range for (kp, kv)."""
    kp_min, kv_min = gain_infima(constants, alpha, gamma_bar)
    return Suggestion(
        alpha=alpha,
        kp_min=kp_min,
        kv_min=kv_min,
        kp=round_up(kp_min),
        kv=round_up(kv_min),
        alpha_range=alpha_range(constants, kp, kv, gamma_bar),
        alpha_range_gains=(kp, kv),
    )
