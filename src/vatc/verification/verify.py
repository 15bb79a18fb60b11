"""``verify_scenario``: every check of :mod:`vatc.verification`, in its order, on one scenario."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vatc import memory
from vatc.model import ManipulatorModel, model_of
from vatc.scenarios import Scenario
from vatc.verification.cache import default_rtol, obtain
from vatc.verification.conditions import (
    FAILS,
    HOLDS,
    UNDECIDED,
    Condition,
    check_conditions,
    forms_summary,
    overall,
)
from vatc.verification.constants import Budget, Constants
from vatc.verification.invariance import InvarianceResult, check_invariance
from vatc.verification.lyapunov_check import FormResult, Region, check_lyapunov
from vatc.verification.sampled_data import SampledData, check_sampled_data
from vatc.verification.synthesis import Suggestion, suggest

if TYPE_CHECKING:
    from vatc.verification.decrease_certificate import DecreaseCertificate
    from vatc.verification.sampled_certified import FamilyBest, SampledCertificate


@dataclass
class VerificationResult:
    """Everything ``vatc verify`` reports."""

    scenario: Scenario
    constants: Constants
    conditions: dict[str, Condition]
    suggestion: Suggestion
    lyapunov: dict[str, FormResult] | None
    region: Region | None
    invariance: InvarianceResult | None
    sampled_data: SampledData | None = None
    timings: dict = field(default_factory=dict)
    #: the certified sampling period of the scenario's gains, of the suggested gains, and
    #: the family's best (``suggest_h``) — :mod:`.sampled_certified`
    sampled_certificate: SampledCertificate | None = None
    suggested_certificate: SampledCertificate | None = None
    family: FamilyBest | None = None
    #: the certified decrease (32) for the halved V — :mod:`.decrease_certificate`
    decrease: DecreaseCertificate | None = None
    #: where the constants came from: "computed", "memory" or "disk" (:mod:`.cache`)
    constants_source: str = "computed"

    @property
    def status(self) -> str:
        """holds, fails or undecided (:func:`.conditions.overall`)."""
        return overall(self.conditions)

    @property
    def holds(self) -> bool:
        """Every condition holds."""
        return self.status == HOLDS

    def failed(self) -> list[str]:
        return [k for k, c in self.conditions.items() if c.status == FAILS]

    def undecided(self) -> list[str]:
        return [k for k, c in self.conditions.items() if c.status == UNDECIDED]

    def forms(self) -> list[str]:
        return forms_summary(self.conditions)

    @property
    def positive_definite_certified(self) -> bool:
        """V of (24) is positive definite by (25): (16) holds and λm{M} > 0 (certified)."""
        return self.conditions["16"].holds and self.constants.lambda_m.usable


def verify_scenario(
    scenario: Scenario,
    *,
    rtol: float | None = None,
    budget: Budget | None = None,
    samples: int = 20000,
    lyapunov: bool = True,
    run: bool = True,
    suggest_h: bool = False,
    progress: Callable[[str], None] | None = None,
    use_cache: bool | None = None,
) -> VerificationResult:
    """Run every check of :mod:`vatc.verification` (its docstring lists them) on ``scenario``.

    ``rtol``: None for :func:`default_rtol`; ``budget``: None for :class:`Budget`'s default.
    The constants come from :mod:`.cache` (memory, disk, else computed and stored);
    ``use_cache=False`` neither reads nor writes the disk (None: ``$VATC_CONSTANTS_CACHE``).
    A SIGINT or SIGTERM raises :class:`vatc.errors.Interrupted` between two native calls
    (while :func:`vatc.interrupts.handling_signals` is active, as in every vatc command).
    """
    import time

    memory.require_verification(scenario.model.n, scenario.model.n_theta, samples)
    timings = {}
    start = time.perf_counter()
    model = model_of(scenario.model)
    rtol = default_rtol(model.description) if rtol is None else float(rtol)
    found = obtain(
        scenario.model,
        scenario.trajectory,
        scenario.horizon,
        rtol=rtol,
        budget=budget or Budget(),
        progress=progress,
        use_disk=use_cache,
    )
    assert found is not None  # computed when not cached
    constants = found.constants
    timings["certification"] = time.perf_counter() - start
    conditions = check_conditions(scenario, constants)
    # --suggest (suggest_h) also searches the gains that pass the sampled check at the step
    step = scenario.step if suggest_h else None
    suggestion = suggest(
        constants, scenario.alpha, scenario.kp, scenario.kv, scenario.gamma_bar, step=step
    )
    lam1, lam2 = conditions["lambda1"].lhs, conditions["lambda2"].lhs
    t0 = time.perf_counter()
    sampled = check_sampled_data(
        constants, scenario.kp, scenario.kv, scenario.step, (suggestion.kp, suggestion.kv)
    )
    timings["sampled_data"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    certs = _sampling_certificates(scenario, model, constants, suggestion, suggest_h)
    timings["sampled_certified"] = time.perf_counter() - t0
    lyap = region = inv = decrease = None
    if lyapunov:
        if progress:
            progress("Lyapunov function: sampling and local search")
        t0 = time.perf_counter()
        region = Region.from_scenario(scenario, model)
        lyap = check_lyapunov(scenario, model, lam1, lam2, region=region, samples=samples)
        timings["lyapunov"] = time.perf_counter() - t0
        if progress:
            progress("decrease (32): interval branch and bound")
        t0 = time.perf_counter()
        from vatc.verification.decrease_certificate import certify_decrease

        decrease = certify_decrease(scenario, model, lam1, lam2, constants.dqd.upper, region=region)
        timings["decrease_certificate"] = time.perf_counter() - t0
    if run:
        if progress:
            progress("invariance: reference simulation")
        t0 = time.perf_counter()
        inv = check_invariance(scenario, lam1, lam2, constants.lambda_M.upper, progress=progress)
        timings["invariance"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - start
    return VerificationResult(
        scenario=scenario,
        constants=constants,
        conditions=conditions,
        suggestion=suggestion,
        lyapunov=lyap,
        region=region,
        invariance=inv,
        sampled_data=sampled,
        timings=timings,
        sampled_certificate=certs[0],
        suggested_certificate=certs[1],
        family=certs[2],
        decrease=decrease,
        constants_source=found.source,
    )


def _sampling_certificates(
    scenario: Scenario,
    model: ManipulatorModel,
    constants: Constants,
    suggestion: Suggestion,
    family: bool,
) -> tuple[SampledCertificate, SampledCertificate | None, FamilyBest | None]:
    """h* for the scenario's gains and for the suggested ones; with ``family``, the largest
    h* over the gains of the family (what ``--suggest`` aims at 1 ms with)."""
    from vatc.verification.sampled_certified import certify_sampling, certify_sups, family_h_star

    own = check_conditions(scenario, constants)
    lam1, lam2 = own["lambda1"].lhs, own["lambda2"].lhs
    sups = certify_sups(scenario, model)
    mine = certify_sampling(scenario, model, constants, lam1, lam2, sups=sups)
    sug_sc = scenario.replace(kp=suggestion.kp, kv=suggestion.kv, alpha=suggestion.alpha)
    sug = check_conditions(sug_sc, constants)
    theirs = certify_sampling(
        sug_sc, model, constants, sug["lambda1"].lhs, sug["lambda2"].lhs, sups=sups
    )
    best = family_h_star(scenario, model, constants, sups) if family else None
    return mine, theirs, best


__all__ = ["Budget", "VerificationResult", "default_rtol", "verify_scenario"]
