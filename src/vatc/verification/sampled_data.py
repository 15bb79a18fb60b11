"""Sampled-data check: is the control law (11) still stable when sampled at the FMU step h?

The theorem is in continuous time. The controller FMU samples q, q̇ at t_k = k·h and holds τ
over [t_k, t_k + h] (zero-order hold, :mod:`vatc.cosim.master`). A high-gain PD loop on a
small inertia is then unstable once kv·h/m is too large, whatever the theorem says.

Model (indicative, **not a certificate**): freeze M(q), take the adaptation as exact
(Φ_d θ̂ + Λ cancels the desired dynamics) and drop Coriolis and gravity. With Kp = kp I and
Kv = kv I (13), (1) under (11) is M ë = −kp e − kv ė, which decouples along the eigenvectors
of M: in a direction of modal inertia m ∈ [λm{M}, λM{M}] (P2, (3)),

    ë = u/m,  u_k = −kp e_k − kv ė_k  held over [t_k, t_k + h].

The exact ZOH discretisation of the double integrator gives

    e_{k+1} = e_k + h ė_k + h²/(2m) u_k,   ė_{k+1} = ė_k + (h/m) u_k,

i.e. x_{k+1} = A(m, h) x_k with the 2×2 closed-loop matrix of :func:`closed_loop_matrix`, and
ρ(m, h) its spectral radius. Stable iff ρ < 1 for every m of the range.

Jury's criterion on z² − tr(A) z + det(A) (a = h²kp/m, b = h kv/m: tr = 2 − a/2 − b,
det = 1 − b + a/2) gives the exact conditions a > 0, b < 2 and a/2 < b, i.e.
kp > 0, kv > 0 and h < min(2m/kv, 2kv/kp): linear in h, so the stable steps form an interval
(0, h_max) and bisection on h finds h_max. The code does not use this closed form (the tests
check the code against it): ρ comes from the eigenvalues, worst over a grid of m.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from vatc.verification.constants import Constants

GRID = 400  # modal inertias on a log grid over [λm, λM], plus both endpoints
BISECTIONS = 60  # halvings of the bracket on h: far below any step that matters

MODEL_NOTE = (
    "frozen-inertia linearisation of the error dynamics, τ held over each step (ZOH); "
    "Coriolis, gravity and adaptation ignored: indicative, not a certificate"
)


def jury_max_step(kp: float, kv: float, m_lo: float) -> float:
    """The closed form of the stable steps: h < min(2m/kv, 2kv/kp), worst at the smallest
    modal inertia m_lo (module docstring; kp, kv, m_lo > 0). Gain synthesis uses it as the
    sampled-data constraints kv < 2m_lo/h and kp < 2kv/h; :func:`max_stable_step` finds the
    same step numerically."""
    return min(2.0 * m_lo / kv, 2.0 * kv / kp)


def closed_loop_matrix(kp: float, kv: float, m: npt.ArrayLike, h: float) -> np.ndarray:
    """A(m, h) of x_{k+1} = A x_k, x = (e, ė), for each modal inertia in ``m``: (..., 2, 2)."""
    m = np.asarray(m, dtype=float)
    c_e = h * h / (2.0 * m)  # effect of the held u on e_{k+1}
    c_de = h / m  # and on ė_{k+1}
    a = np.empty(m.shape + (2, 2))
    a[..., 0, 0] = 1.0 - c_e * kp
    a[..., 0, 1] = h - c_e * kv
    a[..., 1, 0] = -c_de * kp
    a[..., 1, 1] = 1.0 - c_de * kv
    return a


def spectral_radius(kp: float, kv: float, m: npt.ArrayLike, h: float) -> np.ndarray:
    """ρ(A(m, h)) for each modal inertia in ``m``."""
    return np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(kp, kv, m, h))), axis=-1)


def inertia_grid(m_lo: float, m_hi: float, points: int = GRID) -> np.ndarray:
    """A log grid over [m_lo, m_hi] with both endpoints exactly."""
    if m_hi <= m_lo:
        return np.array([m_lo])
    grid = np.geomspace(m_lo, m_hi, points)
    grid[0], grid[-1] = m_lo, m_hi
    return grid


def worst_radius(
    kp: float, kv: float, m_lo: float, m_hi: float, h: float, points: int = GRID
) -> tuple[float, float]:
    """(max ρ over the inertia grid, the m where it is attained)."""
    grid = inertia_grid(m_lo, m_hi, points)
    rho = spectral_radius(kp, kv, grid, h)
    i = int(np.argmax(rho))
    return float(rho[i]), float(grid[i])


def max_stable_step(
    kp: float, kv: float, m_lo: float, m_hi: float, h0: float, points: int = GRID
) -> float | None:
    """The largest h with max_m ρ(m, h) < 1, by bisection; None if no step is stable.

    The bracket starts at h0 and is widened by factors of 2 (down to h0·2⁻⁴⁰, up to h0·2⁴⁰);
    every evaluation takes the worst m of the grid at that h (the worst m may move with h).
    ``math.inf`` if even h0·2⁴⁰ is stable.
    """

    def stable(h: float) -> bool:
        return worst_radius(kp, kv, m_lo, m_hi, h, points)[0] < 1.0

    lo = hi = h0
    if stable(h0):
        for _ in range(40):
            hi *= 2.0
            if not stable(hi):
                break
            lo = hi
        else:
            return math.inf
    else:
        for _ in range(40):
            lo /= 2.0
            if stable(lo):
                break
            hi = lo
        else:
            return None
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return lo


@dataclass
class SampledLoop:
    """ρ at the step h for one (kp, kv) and one range of modal inertias."""

    kp: float
    kv: float
    step: float
    inertia_range: tuple[float, float]
    spectral_radius: float
    worst_inertia: float
    max_stable_step: float | None

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def to_json(self) -> dict:
        doc = asdict(self)
        doc["inertia_range"] = list(self.inertia_range)
        doc["stable"] = self.stable
        if self.max_stable_step is not None and math.isinf(self.max_stable_step):
            doc["max_stable_step"] = None  # JSON has no inf; "stable" says which
        return doc


def sampled_loop(kp: float, kv: float, m_lo: float, m_hi: float, h: float) -> SampledLoop:
    """ρ(h) worst over [m_lo, m_hi] and the largest stable step, for the gains kp, kv."""
    rho, m_worst = worst_radius(kp, kv, m_lo, m_hi, h)
    return SampledLoop(
        kp=float(kp),
        kv=float(kv),
        step=float(h),
        inertia_range=(float(m_lo), float(m_hi)),
        spectral_radius=rho,
        worst_inertia=m_worst,
        max_stable_step=max_stable_step(kp, kv, m_lo, m_hi, h),
    )


def _inertia_problem(m_lo: float, m_hi: float, which: str) -> str | None:
    """Why [m_lo, m_hi] cannot be used as a range of modal inertias, or None."""
    if not (math.isfinite(m_lo) and math.isfinite(m_hi)):
        return f"the {which} range of modal inertias [{m_lo:g}, {m_hi:g}] is not finite"
    if m_lo <= 0:
        return (
            f"the {which} lower bound of λm{{M}} is {m_lo:.6g}, not positive (the search "
            "stopped at its budget?): a larger --budget or --rtol gives a usable bound"
        )
    return None


@dataclass
class SampledData:
    """The sampled-data check of ``vatc verify``.

    ``certified``: m over [certified λm, certified λM] ⊇ the true eigenvalue range of M(q);
    ``attained``: m over [attained λm, attained λM] ⊆ it (eigenvalues M really has). The
    reported figures are the certified range's (the wider one: the worse ρ); ``suggested``
    is the same for the gains of ``--suggest``. Where a range is unusable (a certified λm
    that is not positive: a search stopped at its budget) that loop is None and ``note``
    says why; the check is then undecided, never a crash.
    """

    certified: SampledLoop | None
    attained: SampledLoop | None
    suggested: SampledLoop | None = None
    note: str | None = None

    @property
    def stable(self) -> bool | None:
        """True/False on the certified range; None when that range is unusable."""
        return None if self.certified is None else self.certified.stable

    @property
    def status(self) -> str:
        return {True: "stable", False: "unstable", None: "undecided"}[self.stable]

    def to_json(self) -> dict:
        main = self.certified or self.attained
        c = main.to_json() if main is not None else {}
        return {
            "status": self.status,
            "step": c.get("step"),
            "spectral_radius": c.get("spectral_radius") if self.certified else None,
            "stable": self.stable,
            "max_stable_step": c.get("max_stable_step") if self.certified else None,
            "worst_inertia": c.get("worst_inertia") if self.certified else None,
            "inertia_range": c.get("inertia_range") if self.certified else None,
            "gains": {"kp": c.get("kp"), "kv": c.get("kv")},
            "attained": None if self.attained is None else self.attained.to_json(),
            "suggested": None if self.suggested is None else self.suggested.to_json(),
            "note": self.note,
            "model": MODEL_NOTE,
            "label": "indicative",
        }


def check_sampled_data(
    constants: Constants,
    kp: float,
    kv: float,
    step: float,
    suggested: tuple[float, float] | None = None,
) -> SampledData:
    """The sampled-data check at ``step`` for (kp, kv) and, if given, the suggested (kp, kv).

    ``constants``: :class:`vatc.verification.constants.Constants` (λm{M}, λM{M}, certified and
    attained), for any number of links (only the range of modal inertias enters).
    """
    cert = (constants.lambda_m.certified, constants.lambda_M.certified)
    att = (constants.lambda_m.attained, constants.lambda_M.attained)
    cert_problem = _inertia_problem(*cert, "certified")
    att_problem = _inertia_problem(*att, "attained")
    certified = None if cert_problem else sampled_loop(kp, kv, *cert, step)
    usable = suggested is not None and certified is not None and min(suggested) > 0
    return SampledData(
        certified=certified,
        attained=None if att_problem else sampled_loop(kp, kv, *att, step),
        suggested=sampled_loop(suggested[0], suggested[1], *cert, step)
        if usable and suggested is not None
        else None,
        note=cert_problem or att_problem,
    )
