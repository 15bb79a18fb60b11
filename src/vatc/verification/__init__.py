"""Verification of the theorem for a scenario: constants, conditions, Lyapunov function, run.

``verify_scenario(scenario)`` answers, in order:

1. the constants of P2–P4 and η, certified by interval branch and bound over the model's own
   CasADi expressions (:mod:`.constants`, :mod:`.intervals`, :mod:`.branch_bound`);
2. the conditions (16)–(18), λ1 > 0, λ2 > 0 (:mod:`.conditions`), and the smallest gains
   that satisfy them (:mod:`.synthesis`);
3. whether V of (24), printed and halved, is positive and decreases as (32) claims on the
   operating region (:mod:`.lyapunov_check`, sampling plus IPOPT: counterexamples only);
4. whether V(t) stays within the proof's bound along the reference run and A2 holds there
   (:mod:`.invariance`);
5. whether the loop stays stable when the controller is sampled at the FMU step h with τ held
   (:mod:`.sampled_data`: a frozen-inertia linearisation, indicative, not a certificate).
"""

from __future__ import annotations

# Imported lazily (PEP 562) so that the light modules of the package (constant_table) load
# without casadi or numpy: ``vatc --help`` and the sweep's column names read them.
from typing import TYPE_CHECKING

from vatc.lazy import lazy_names

if TYPE_CHECKING:
    from vatc.verification.constants import Budget
    from vatc.verification.verify import VerificationResult, default_rtol, verify_scenario

__getattr__ = lazy_names(
    __name__,
    {
        "Budget": "vatc.verification.constants",
        "VerificationResult": "vatc.verification.verify",
        "default_rtol": "vatc.verification.verify",
        "verify_scenario": "vatc.verification.verify",
    },
)


__all__ = ["Budget", "VerificationResult", "default_rtol", "verify_scenario"]
