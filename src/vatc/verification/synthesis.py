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

Gains for the sampled controller (:func:`deployable`): the controller FMU holds τ over the
communication step h, and the sampled-data check (:mod:`.sampled_data`, Jury's criterion on
the frozen-inertia loop) is stable exactly when kv < 2λm/h and kp < 2kv/h (λm the certified
lower bound of λm{M}). Those are upper bounds on the gains, against the lower bounds kp*(α),
kv*(α) above: kv*(α) grows with α, kp*(α) falls. For each α the smallest gains that pass are
kp = kp*(α), kv = max(kv*(α), kp*(α)·h/2) (minimal in both at once); over α, "smallest" is
the least kp + kv, with the sampled loop stable up to h/0.9 (10 % room; less when only less
exists). Γ enters neither the conditions nor the sampled-data check, so it is not searched.
The longest step at which some gains of the family pass is
h_max = max over α of min(2λm/kv*(α), 2√(λm/kp*(α))) (for one α the best kv is
max(kv*, √(λm kp*)), where the two limits meet). Above it the report names the constraints
that exclude each other, with their numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vatc.verification import intervals as iv
from vatc.verification.conditions import common_bracket, enclosures
from vatc.verification.constants import Constants
from vatc.verification.report_blocks import number
from vatc.verification.sampled_data import SampledLoop, jury_max_step, sampled_loop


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
    #: gains that also pass the sampled-data check at the step (:func:`deployable`)
    deployable: Deployable | None = None

    def to_json(self) -> dict:
        return {
            "deployable": None if self.deployable is None else self.deployable.to_json(),
            "alpha": self.alpha,
            "kp_infimum": self.kp_min,
            "kv_infimum": self.kv_min,
            "kp": self.kp,
            "kv": self.kv,
            "alpha_range": list(self.alpha_range) if self.alpha_range else None,
            "alpha_range_for": {"kp": self.alpha_range_gains[0], "kv": self.alpha_range_gains[1]},
        }


def round_up(x: float, digits: int = 4) -> float:
    """The smallest number with ``digits`` significant digits strictly above x (x itself
    when it is not finite: a constant whose search gave no finite bound)."""
    if not math.isfinite(x):
        return x
    if x <= 0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    y = math.ceil(x / scale) * scale
    if y <= x:
        y += scale
    return float(f"{y:.{digits}g}") if float(f"{y:.{digits}g}") > x else y


def _upper(constants: Constants, name: str) -> float:
    return constants.interval(name)[1]


def infima(
    constants: Constants, alpha: np.ndarray, gamma_bar: float
) -> tuple[np.ndarray, np.ndarray]:
    """(kp*, kv*) of the module docstring for each α of an array, rounded upwards.

    The upper ends of the conditions' own enclosures: every constant enters with a positive
    sign (α > 0), so these are the formulas at the certified values.
    """
    lam, c1, v, eta = enclosures(constants)
    a = iv.point(np.asarray(alpha, dtype=float))
    bracket = common_bracket(constants, a, gamma_bar)
    kv = iv.add(iv.add(iv.mul(a, lam), iv.mul(c1, v)), iv.mul(iv.point(0.5), bracket))
    kp = iv.add(eta, iv.div(bracket, iv.mul(iv.point(2.0), a)))
    return np.asarray(kp[1], dtype=float), np.asarray(kv[1], dtype=float)


def gain_infima(constants: Constants, alpha: float, gamma_bar: float) -> tuple[float, float]:
    """(kp*, kv*) of the module docstring for one α, rounded upwards (:func:`infima`)."""
    kp, kv = infima(constants, np.asarray(alpha, dtype=float), gamma_bar)
    return float(kp), float(kv)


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
    constants: Constants,
    alpha: float,
    kp: float,
    kv: float,
    gamma_bar: float,
    step: float | None = None,
) -> Suggestion:
    """The smallest gains for ``alpha`` and the α range for (kp, kv); with ``step``, also the
    smallest gains of the family that pass the sampled-data check there (:func:`deployable`)."""
    kp_min, kv_min = gain_infima(constants, alpha, gamma_bar)
    return Suggestion(
        alpha=alpha,
        kp_min=kp_min,
        kv_min=kv_min,
        kp=round_up(kp_min),
        kv=round_up(kv_min),
        alpha_range=alpha_range(constants, kp, kv, gamma_bar),
        alpha_range_gains=(kp, kv),
        deployable=None if step is None else deployable(constants, gamma_bar, step, alpha),
    )


# --- gains for the sampled controller (module docstring, last paragraph) ---------------------

ROOM = 0.9  # the suggestion is stable up to step/ROOM where such gains exist
ALPHAS = np.geomspace(1e-8, 1e4, 2401)  # α searched (then refined about the best)
REFINE = 401


@dataclass(frozen=True)
class Need:
    """One constraint with its number: ``source`` needs ``gain relation value``."""

    source: str  # "λ1 > 0", "λ2 > 0", "the loop sampled at 1 ms", ...
    gain: str  # "kp", "kv" or "α"
    relation: str  # ">" or "<"
    value: float

    def text(self) -> str:
        return f"{self.source} needs {self.gain} {self.relation} {number(self.value, 6)}"

    def to_json(self) -> dict:
        return {
            "needs": self.source,
            "gain": self.gain,
            "relation": self.relation,
            "value": self.value,
        }


@dataclass(frozen=True)
class Clash:
    """Two needs that exclude each other (``low.value ≥ high.value``), ``where`` they do."""

    where: str  # "for every α > 0" or "at α = 4"
    low: Need  # gain > low.value
    high: Need  # gain < high.value

    def text(self) -> str:
        return f"{self.where}: {self.low.text()}; {self.high.text()}"

    def to_json(self) -> dict:
        return {"where": self.where, "low": self.low.to_json(), "high": self.high.to_json()}


@dataclass
class Gains:
    """One gain set of the family and the longest step the sampled-data check allows it."""

    alpha: float
    kp: float
    kv: float
    kp_infimum: float  # kp*(α)
    kv_infimum: float  # kv*(α)
    max_step: float  # min(2λm/kv, 2kv/kp) (:func:`.sampled_data.jury_max_step`)

    def to_json(self) -> dict:
        return {
            "alpha": self.alpha,
            "kp": self.kp,
            "kv": self.kv,
            "kp_infimum": self.kp_infimum,
            "kv_infimum": self.kv_infimum,
            "max_stable_step": self.max_step,
        }


@dataclass
class Deployable:
    """Gains that satisfy (16)–(18), λ1, λ2 > 0 and the sampled-data check at ``step``.

    ``gains`` None when none of the family do: then ``clashes`` say why, with numbers.
    ``longest``: the longest step at which some gains pass (h_max), with those gains;
    ``loop``: the sampled-data check of :mod:`.sampled_data` (ρ numerically) for ``gains``.
    ``note``: why nothing could be searched (a certified λm that is not positive), else None.
    """

    step: float
    lambda_m: float  # the certified lower bound the sampled-data check uses
    gains: Gains | None = None
    longest: Gains | None = None
    loop: SampledLoop | None = None
    room: float = ROOM  # step / gains.max_step aimed at
    clashes: list[Clash] = field(default_factory=list)
    note: str | None = None

    @property
    def found(self) -> bool:
        return self.gains is not None

    def limits(self, kv: float | None = None) -> tuple[float, float]:
        """The sampled-data check's upper limits at the step: kv < 2λm/h, kp < 2kv/h (kv
        the given one, else the largest the first limit allows)."""
        kv_max = 2.0 * self.lambda_m / self.step
        return kv_max, 2.0 * (kv_max if kv is None else kv) / self.step

    def to_json(self) -> dict:
        kv_max, kp_max = self.limits(None if self.gains is None else self.gains.kv)
        return {
            "step": self.step,
            "found": self.found,
            "gains": None if self.gains is None else self.gains.to_json(),
            "stable_up_to": None if self.gains is None else self.gains.max_step,
            "sampled_limits": {"kv_max": kv_max, "kp_max": kp_max, "lambda_m": self.lambda_m},
            "longest_step": None if self.longest is None else self.longest.to_json(),
            "sampled_check": None if self.loop is None else self.loop.to_json(),
            "conflicts": [c.to_json() for c in self.clashes],
            "conflict_text": [c.text() for c in self.clashes],
            "note": self.note,
            "criterion": "sampled-data check (frozen-inertia linearisation, indicative): "
            "h < min(2λm/kv, 2kv/kp), λm certified",
        }


def _step_text(h: float) -> str:
    return f"{number(h * 1e3, 4)} ms"


def _rounded(
    constants: Constants,
    gamma_bar: float,
    alpha: float,
    kv_of: Callable[[float, float], float],
    lam_m: float,
    step: float,
) -> Gains | None:
    """The gains at α rounded to 4 digits (kp*, kv* recomputed there; kv = kv_of(kp*, kv*)),
    kp and kv rounded up to the fewest digits (4 to 10) that still pass at ``step``."""
    a = float(f"{alpha:.4g}")
    kp_inf, kv_inf = gain_infima(constants, a, gamma_bar)
    kv = kv_of(kp_inf, kv_inf)
    for digits in range(4, 11):
        kp_r, kv_r = round_up(kp_inf, digits), round_up(kv, digits)
        h = jury_max_step(kp_r, kv_r, lam_m)
        if step < h:
            return Gains(a, kp_r, kv_r, kp_inf, kv_inf, h)
    return None


def _longest(
    constants: Constants, gamma_bar: float, lam_m: float
) -> tuple[float, float, float, float]:
    """(h_max, α, kp*, kv): the longest step of the family and its gains (module docstring):
    kv = max(kv*, √(λm kp*)) maximises min(2λm/kv, 2kv/kp*) at one α."""

    def best(alphas: np.ndarray) -> tuple[float, float, float, float, int]:
        kp, kv_inf = infima(constants, alphas, gamma_bar)
        kv = np.maximum(kv_inf, np.sqrt(lam_m * kp))
        h = np.minimum(2.0 * lam_m / kv, 2.0 * kv / kp)
        h = np.where(np.isfinite(h), h, 0.0)
        i = int(np.argmax(h))
        return float(h[i]), float(alphas[i]), float(kp[i]), float(kv[i]), i

    _, _, _, _, i = best(ALPHAS)
    lo, hi = ALPHAS[max(i - 1, 0)], ALPHAS[min(i + 1, ALPHAS.size - 1)]
    h, a, kp, kv, _ = best(np.geomspace(lo, hi, REFINE))
    return h, a, kp, kv


def _smallest(constants: Constants, gamma_bar: float, lam_m: float, design: float) -> float | None:
    """The α of least kp* + kv with kv = max(kv*, kp*·h/2) passing at ``design`` (strictly
    inside both limits), or None: a log grid of α, then a finer one about its best."""

    def best(alphas: np.ndarray) -> float | None:
        kp, kv_inf = infima(constants, alphas, gamma_bar)
        kv = np.maximum(kv_inf, kp * design / 2.0 * (1 + 1e-9))
        ok = np.isfinite(kp) & np.isfinite(kv) & (kv < 2.0 * lam_m / design)
        if not ok.any():
            return None
        return float(alphas[int(np.argmin(np.where(ok, kp + kv, np.inf)))])

    coarse = best(ALPHAS)
    if coarse is None:
        return None
    i = int(np.searchsorted(ALPHAS, coarse))
    fine = np.geomspace(ALPHAS[max(i - 1, 0)], ALPHAS[min(i + 1, ALPHAS.size - 1)], REFINE)
    return best(fine) or coarse


def _clashes(
    constants: Constants, gamma_bar: float, lam_m: float, step: float, alpha: float
) -> list[Clash]:
    """The constraints that exclude each other at ``step``: at the scenario's α, and for
    the whole family (what no choice of α removes), each with its numbers."""
    sampled = f"the loop sampled at {_step_text(step)}"
    kv_max = 2.0 * lam_m / step  # kv < 2λm/h
    kp_max = 2.0 * kv_max / step  # kp < 2kv/h with kv at its largest
    kp_sampled = f"{sampled} (kp < 2kv/h, kv < {number(kv_max, 6)})"
    out: list[Clash] = []
    kp_a, kv_a = gain_infima(constants, alpha, gamma_bar)
    here = f"at α = {number(alpha, 6)}"
    if kv_a >= kv_max:
        out.append(Clash(here, Need("λ1 > 0", "kv", ">", kv_a), Need(sampled, "kv", "<", kv_max)))
    if kp_a >= kp_max:
        out.append(
            Clash(here, Need("λ2 > 0", "kp", ">", kp_a), Need(kp_sampled, "kp", "<", kp_max))
        )
    # the family: kv*(α) falls to c1‖q̇d‖ + η/2 as α → 0, kp*(α) to η + ½c1(‖q̇d‖ + γ̄) as α → ∞
    every = "for every α > 0"
    kv0 = gain_infima(constants, float(ALPHAS[0]), gamma_bar)[1]
    kp_inf_large = gain_infima(constants, float(ALPHAS[-1]), gamma_bar)[0]
    if kv0 >= kv_max:
        low = Need("λ1 > 0 (its least kv*, as α → 0)", "kv", ">", kv0)
        out.append(Clash(every, low, Need(sampled, "kv", "<", kv_max)))
    elif kp_inf_large >= kp_max:
        low = Need("λ2 > 0 (its least kp*, as α → ∞)", "kp", ">", kp_inf_large)
        out.append(Clash(every, low, Need(kp_sampled, "kp", "<", kp_max)))
    else:  # each alone is met by some α, not both by one: the α ranges are disjoint
        kp_all, kv_all = infima(constants, ALPHAS, gamma_bar)
        a_hi = float(ALPHAS[kv_all < kv_max].max())  # kv*(α) < 2λm/h: α below a_hi
        a_lo = float(ALPHAS[kp_all < kp_max].min())  # kp*(α) < 4λm/h²: α above a_lo
        out.append(
            Clash(
                every,
                Need(f"λ2 > 0 with {kp_sampled}", "α", ">", a_lo),
                Need(f"λ1 > 0 with {sampled} (kv < {number(kv_max, 6)})", "α", "<", a_hi),
            )
        )
    return out


def deployable(constants: Constants, gamma_bar: float, step: float, alpha: float) -> Deployable:
    """The smallest gains of the family (module docstring) that pass (16)–(18), λ1, λ2 > 0
    and the sampled-data check at ``step``; or, where none do, the clashing constraints (at
    the scenario's ``alpha`` and for every α) and the longest step at which some gains do."""
    lam_m = float(constants.lambda_m.certified)
    out = Deployable(step=float(step), lambda_m=lam_m)
    if not (math.isfinite(lam_m) and lam_m > 0):
        out.note = (
            f"the certified lower bound of λm{{M}} is {number(lam_m, 6)}, not positive: the "
            "sampled-data check has no inertia to work with (a larger --budget)"
        )
        return out
    unbounded = [c.symbol for c in constants.items() if not math.isfinite(c.upper)]
    if unbounded:
        out.note = (
            f"{', '.join(unbounded)}: no finite certified bound (the search stopped at its "
            "budget), so no gains can be shown to satisfy the conditions (a larger --budget)"
        )
        return out
    h_max, a_max, kp_max_inf, kv_max = _longest(constants, gamma_bar, lam_m)
    kv_max_inf = gain_infima(constants, a_max, gamma_bar)[1]
    # the gains at h_max itself sit on the limit: rounded up they pass any step a little below
    out.longest = Gains(a_max, kp_max_inf, kv_max, kp_max_inf, kv_max_inf, h_max)
    if not step < h_max:
        out.clashes = _clashes(constants, gamma_bar, lam_m, step, alpha)
        return out
    design = step / ROOM
    choice = _smallest(constants, gamma_bar, lam_m, design) if design < h_max else None
    if choice is not None:

        def kv_design(kp: float, kv: float) -> float:
            return max(kv, kp * design / 2.0 * (1 + 1e-9))

        out.gains = _rounded(constants, gamma_bar, choice, kv_design, lam_m, step)
    if out.gains is None:  # less than 10 % room: the gains of the widest margin
        out.room = step / h_max

        def kv_widest(kp: float, kv: float) -> float:
            return max(kv, math.sqrt(lam_m * kp))

        out.gains = _rounded(constants, gamma_bar, a_max, kv_widest, lam_m, step)
    if out.gains is not None:
        g = out.gains
        m_hi = float(constants.lambda_M.certified)
        out.loop = sampled_loop(g.kp, g.kv, lam_m, max(m_hi, lam_m), step)
    else:  # within rounding of h_max
        out.clashes = _clashes(constants, gamma_bar, lam_m, step, alpha)
    return out
