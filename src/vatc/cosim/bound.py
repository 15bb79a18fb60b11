"""The invariance check's bound along a co-simulation: W(t) with V(t) ≤ W(t) if the proof holds.

``vatc verify`` compares V(t) of the reference run with the solution W of the comparison
inequality V̇ ≤ −μ(t) V + r(t) (:mod:`vatc.verification.invariance`: μ from λ1, λ2 and the
certified λM{M}, r from the anchor of the update law). The traces carry the same W along the
co-simulation, computed with the same functions (``comparison_terms``, ``comparison_bound``)
from the controller's λ(t) output. When λ1 > 0 or λ2 > 0 fails, as for the paper's gains,
the proof gives nothing and W is the μ = 0 bound V(0) + ∫ r (an observation, not a claim).

W is integrated chunk by chunk (live traces): the comparison equation is first order, so
W continued from W(t_last) over the next rows is the same trapezoid integration restarted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vatc.scenarios import Scenario


@dataclass(frozen=True)
class BoundTerms:
    """μ(t) = min(μ1, λ(t)) (μ1 = 0 when the premises fail), r(t) = λ(t) · r_coeff."""

    premises_hold: bool
    mu1: float
    r_coeff: float


def bound_terms(scenario: Scenario) -> BoundTerms:
    """The terms of W for ``scenario`` (the certified constants take about 0.4 s, or none
    when cached)."""
    from vatc.verification.cache import certified_constants
    from vatc.verification.conditions import check_conditions
    from vatc.verification.invariance import comparison_terms

    # shared with vatc verify and the sweeps: no search once the arm was verified
    constants = certified_constants(scenario)
    conditions = check_conditions(scenario, constants)
    lam1, lam2 = conditions["lambda1"].lhs, conditions["lambda2"].lhs
    return BoundTerms(*comparison_terms(scenario, lam1, lam2, constants.lambda_M.upper))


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
