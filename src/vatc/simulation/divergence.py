"""When a closed-loop run has left the region where the paper's analysis means anything.

One rule for the reference simulation and the co-simulation: a row of signals diverges when
one of them is not finite, or when ‖q̇‖ > 10 γ̄ (far outside the speed bound γ̄ of A2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DIVERGENCE_FACTOR = 10.0  # ‖q̇‖ > 10 γ̄ counts as divergence: far outside A2's region


@dataclass(frozen=True)
class Divergence:
    """The first diverging row: ``index``; ``column`` is the first non-finite signal of that
    row, or ``None`` if the row is finite and too fast."""

    index: int
    column: int | None
    reason: str


def speed_limit(gamma_bar: float) -> float:
    """The ‖q̇‖ beyond which a run counts as diverged: 10 γ̄."""
    return DIVERGENCE_FACTOR * gamma_bar


def first_divergence(signals: np.ndarray, dq: np.ndarray, gamma_bar: float) -> Divergence | None:
    """The first row of ``signals`` (m, k) with a non-finite value, or, all finite, with
    ‖q̇‖ > 10 γ̄ for ``dq`` (m, n) of the same rows; ``None`` if every row is inside."""
    finite = np.isfinite(signals).all(axis=1)
    speed = np.linalg.norm(dq, axis=1)
    limit = speed_limit(gamma_bar)
    fast = np.zeros_like(finite)
    fast[finite] = speed[finite] > limit
    bad = ~finite | fast
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    if fast[i]:
        reason = f"‖q̇‖ = {speed[i]:.4g} rad/s exceeds {DIVERGENCE_FACTOR:g}·γ̄ = {limit:.4g} rad/s"
        return Divergence(i, None, reason)
    return Divergence(i, int(np.argmax(~np.isfinite(signals[i]))), "non-finite state")
