"""The invariance check's bound along a co-simulation: W(t) with V(t) ≤ W(t) if the proof holds.

``vatc verify`` compares V(t) of the reference run with the solution W of the comparison
inequality V̇ ≤ −μ(t) V + r(t) (:mod:`vatc.verification.invariance`: μ from λ1, λ2 and the
certified λM{M}, r from the anchor of the update law). The traces carry the same W along the
co-simulation, computed with the same functions (``comparison_terms``, ``comparison_bound``)
from the controller's λ(t) output. When λ1 > 0 or λ2 > 0 fails, as for the paper's gains,
the proof gives nothing and W is the μ = 0 bound V(0) + ∫ r (an observation, not a claim).

Certifying the constants is the verifier's branch and bound: half a second for the paper's
arm, minutes and gigabytes for a 7-joint arm. So a co-simulation never searches unless
asked (``vatc cosim --certified-bound``). Otherwise the traces take the certified constants
from the constants cache (:mod:`vatc.verification.cache`: an earlier ``vatc verify`` of the
arm, or ``--certified-bound``) when it holds them, and else draw the μ = 0 bound V(0) + ∫ r,
which needs no constant (the same W as with certified constants wherever λ1 > 0 or λ2 > 0
fails). One line before the runs (:func:`announcement`) and the recording's ``run``
property ``bound`` (:attr:`BoundTerms.label`, also in W's legends) say which.

W is integrated chunk by chunk (live traces): the comparison equation is first order, so
W continued from W(t_last) over the next rows is the same trapezoid integration restarted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vatc.scenarios import Scenario

if TYPE_CHECKING:
    from vatc.verification.constants import Constants


@dataclass(frozen=True)
class BoundTerms:
    """μ(t) = min(μ1, λ(t)) (μ1 = 0 when the premises fail), r(t) = λ(t) · r_coeff;
    ``certified``: μ1 from certified constants (else μ1 = 0, no constant used), ``cached``:
    those the constants cache held (no --certified-bound)."""

    premises_hold: bool
    mu1: float
    r_coeff: float
    certified: bool = False
    cached: bool = False

    @property
    def label(self) -> str:
        """Which W this is, for the recording and stderr."""
        if not self.certified:
            return "μ = 0 bound V(0) + ∫ r (no constants certified; --certified-bound)"
        source = "certified constants from the cache" if self.cached else "certified constants"
        if not self.premises_hold:
            return f"{source}; λ1, λ2 > 0 fail: the μ = 0 bound V(0) + ∫ r"
        return f"{source}: the invariance bound of vatc verify"


def announcement(certified: bool, scenario: Scenario | None = None) -> str:
    """The line that says, before a traced run of ``scenario``, which W the traces will
    draw (``certified``: --certified-bound)."""
    if certified:
        return (
            "certifying the verification constants for the bound W in the traces "
            "(seconds for two links, minutes and GBs for 7; --progress shows each)"
        )
    if scenario is not None and cached_constants(scenario) is not None:
        return (
            "the bound W in the traces is from the certified constants in the constants "
            "cache (no search)"
        )
    return (
        "the bound W in the traces is the μ = 0 bound V(0) + ∫ r, from no certified "
        "constant (vatc cosim --certified-bound certifies them: minutes for 7 joints)"
    )


def certified_constants(
    scenario: Scenario, progress: Callable[[str], None] | None = None
) -> Constants:
    """The certified constants of P2–P4 as ``vatc verify`` computes them, from the constants
    cache shared with verify and the sweeps (no search once the arm was verified);
    ``progress`` gets a line per constant."""
    from vatc.verification.cache import certified_constants as cached

    return cached(scenario, progress)


def cached_constants(scenario: Scenario) -> Constants | None:
    """The certified constants if the constants cache holds them, else None (never a
    search). None while the disk cache is off (``VATC_CONSTANTS_CACHE=off``, as in the
    tests): then W never depends on what this process happened to certify before."""
    from vatc.verification import cache

    return cache.cached_constants(scenario) if cache.enabled() else None


def bound_terms(scenario: Scenario, certified: bool = False) -> BoundTerms:
    """The terms of W for ``scenario``: from certified constants if ``certified`` asks for
    them (about 0.4 s for the paper's arm, minutes for a 7-joint arm, none when they are in
    the constants cache) or the cache holds them; else μ1 = 0."""
    from vatc.verification.conditions import check_conditions
    from vatc.verification.invariance import comparison_terms

    constants = certified_constants(scenario) if certified else cached_constants(scenario)
    if constants is None:
        # λ1 = λ2 = 0: the premises fail, μ1 = 0; r needs no constant (λM is not used)
        return BoundTerms(*comparison_terms(scenario, 0.0, 0.0, 1.0))
    conditions = check_conditions(scenario, constants)
    lam1, lam2 = conditions["lambda1"].lhs, conditions["lambda2"].lhs
    terms = comparison_terms(scenario, lam1, lam2, constants.lambda_M.upper)
    return BoundTerms(*terms, certified=True, cached=not certified)


def continue_bound(
    terms: BoundTerms, time: np.ndarray, lam: np.ndarray, start: tuple[float, float, float]
) -> np.ndarray:
    """W on the rows ``time`` (with λ there), continued from ``start`` = (t, W(t), λ(t)) of
    the row before them (for the first rows: (t_0, V(t_0), λ(t_0)), and W(t_0) = V(t_0))."""
    from vatc.verification.invariance import comparison_bound

    t0, w0, lam0 = start
    grid = np.concatenate([[t0], time])
    lams = np.concatenate([[lam0], lam])
    return comparison_bound(grid, w0, lams, terms.mu1, terms.r_coeff)[1:]
