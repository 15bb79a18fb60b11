"""The time-dependent factor λ(t) of the update law (12) and its leak anchor.

Every schedule is one formula, λ(t) = a · e^(−b t) · (t + 1)^(−p), so that the simulator and
the FMUs share one expression and a schedule is three numbers plus an anchor:

==============  ======================  ==========================================
kind            λ(t)                    anchor (θ̂ leaks towards)
==============  ======================  ==========================================
``none``        0                       – (the traditional law, Remark 1)
``exponential`` a e^(−b t)              θ̂(0) (Remark 2, the paper's 20 e^(−t))
``power``       a / (t + 1)^p           θ̂(0) (Remark 2, λ ∈ L1 for p > 1)
``sigma``       σ (constant)            0 (σ-modification, Ioannou & Kokotovic)
==============  ======================  ==========================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vatc.errors import VatcInputError
from vatc.validate import number

if TYPE_CHECKING:  # imported where used: the sweep's options read LAWS without casadi
    import casadi as ca
    import numpy as np

KINDS = ("none", "exponential", "power", "sigma")
#: Each kind's code in the FMUs (the LambdaKind enumeration of modelDescription.xml and the
#: LAMBDA_KIND_* of config.h): 1-based in the order of KINDS.
KIND_CODES = {kind: code for code, kind in enumerate(KINDS, start=1)}
_COEFFS = {"none": (), "exponential": ("a", "b"), "power": ("a", "p"), "sigma": ("sigma",)}


@dataclass(frozen=True)
class LambdaSchedule:
    """λ(t) = a e^(−b t) (t+1)^(−p); ``anchor_initial`` says whether θ̂ leaks to θ̂(0) or 0."""

    kind: str = "exponential"
    a: float = 0.0
    b: float = 0.0
    p: float = 0.0
    anchor_initial: bool = True

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise VatcInputError("lambda_schedule.kind", "one of " + ", ".join(KINDS), self.kind)
        for name in ("a", "b", "p"):
            value = number(getattr(self, name), f"lambda_schedule.{name}", nonneg=True)
            object.__setattr__(self, name, value)

    @classmethod
    def none(cls) -> LambdaSchedule:
        """λ ≡ 0: the traditional law."""
        return cls(kind="none")

    @classmethod
    def exponential(cls, a: float, b: float) -> LambdaSchedule:
        """λ(t) = a e^(−b t)."""
        return cls(kind="exponential", a=a, b=b)

    @classmethod
    def power(cls, a: float, p: float) -> LambdaSchedule:
        """λ(t) = a / (t + 1)^p."""
        return cls(kind="power", a=a, p=p)

    @classmethod
    def sigma(cls, sigma: float) -> LambdaSchedule:
        """σ-modification: θ̂̇ = −σ θ̂ − Γ Φ_dᵀ s."""
        return cls(kind="sigma", a=sigma, anchor_initial=False)

    @classmethod
    def from_mapping(cls, data: Mapping) -> LambdaSchedule:
        """From a scenario's ``[lambda_schedule]`` table: ``kind`` plus its coefficients."""
        if not isinstance(data, Mapping):
            raise VatcInputError("lambda_schedule", "a table with kind and coefficients", data)
        kind = data.get("kind")
        if kind not in KINDS:
            raise VatcInputError("lambda_schedule.kind", "one of " + ", ".join(KINDS), kind)
        allowed = {"kind", *_COEFFS[kind]}
        for key in data:
            if key not in allowed:
                raise VatcInputError(
                    f"lambda_schedule.{key}",
                    f"only {', '.join(sorted(allowed))} for kind = {kind!r}",
                    key,
                )
        for key in _COEFFS[kind]:
            if key not in data:
                raise VatcInputError(f"lambda_schedule.{key}", "a non-negative number (missing)")
        if kind == "none":
            return cls.none()
        if kind == "exponential":
            return cls.exponential(data["a"], data["b"])
        if kind == "power":
            return cls.power(data["a"], data["p"])
        try:
            return cls.sigma(data["sigma"])
        except VatcInputError as err:  # σ is stored as a: name the key the file used
            raise VatcInputError("lambda_schedule.sigma", err.expected, err.got) from None

    def to_mapping(self) -> dict:
        """The ``[lambda_schedule]`` table this schedule was read from."""
        out: dict = {"kind": self.kind}
        if self.kind == "exponential":
            out.update(a=self.a, b=self.b)
        elif self.kind == "power":
            out.update(a=self.a, p=self.p)
        elif self.kind == "sigma":
            out.update(sigma=self.a)
        return out

    def describe(self) -> str:
        """λ(t) in words, for report headers, e.g. ``λ(t) = 20 e^(−1 t)``."""
        a, b, p = self.coefficients()
        if self.kind == "none":
            return "λ ≡ 0 (traditional)"
        if self.kind == "sigma":
            return f"σ-modification, σ = {a:g}"
        if self.kind == "exponential":
            return f"λ(t) = {a:g} e^(−{b:g} t)"
        return f"λ(t) = {a:g} / (t+1)^{p:g}"

    def coefficients(self) -> tuple[float, float, float]:
        """(a, b, p) of the common formula; a = 0 for ``none``."""
        return (0.0 if self.kind == "none" else float(self.a)), float(self.b), float(self.p)

    def anchor(self, theta_hat0: Sequence[float]) -> np.ndarray:
        """θ̂_anchor of (28): θ̂(0) for the variant law, 0 for σ-modification."""
        import numpy as np

        start = np.asarray(theta_hat0, dtype=float)
        return start.copy() if self.anchor_initial else np.zeros_like(start)

    def is_integrable(self) -> bool:
        """λ ∈ L1(0, ∞), the condition of Remark 2 for asymptotic tracking."""
        a, b, p = self.coefficients()
        return a == 0 or b > 0 or p > 1

    def __call__(self, t: float) -> float:
        a, b, p = self.coefficients()
        return a * math.exp(-b * t) * (t + 1.0) ** (-p)


def lambda_expression(
    t: ca.SX | ca.MX | float,
    a: ca.SX | ca.MX | float,
    b: ca.SX | ca.MX | float,
    p: ca.SX | ca.MX | float,
) -> ca.SX | ca.MX | float:
    """λ(t) = a e^(−b t) (t + 1)^(−p) as a CasADi expression (any of SX/MX/float)."""
    import casadi as ca

    return a * ca.exp(-b * t) * (t + 1) ** (-p)


#: the laws a run may use: the scenario's own λ schedule, the traditional law, σ-modification
LAWS = ("variant", "traditional", "sigma")


def schedule_for(law: str, variant: LambdaSchedule, sigma: float | None = None) -> LambdaSchedule:
    """The λ schedule of ``law``, the one mapping of simulate, compare, cosim and sweep.

    ``variant``: ``variant`` itself (the scenario's λ of the update law (12)); ``traditional``:
    λ ≡ 0 (Remark 1); ``sigma``: σ-modification with ``sigma`` (θ̂ leaking to 0). The scenario
    is not taken whole (it ranks above ``control``): pass ``scenario.lambda_schedule``.
    """
    if law == "variant":
        return variant
    if law == "traditional":
        return LambdaSchedule.none()
    if law == "sigma":
        if sigma is None:
            raise VatcInputError("sigma", "a number for the sigma law (missing)")
        return LambdaSchedule.sigma(float(sigma))
    raise VatcInputError("law", "one of " + ", ".join(LAWS), law)
