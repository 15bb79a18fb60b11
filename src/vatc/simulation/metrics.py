"""Transient metrics of one run (the paper's Fig. 2 and Fig. 3, as numbers).

With ‖q̃(t)‖ the Euclidean norm of the tracking error and the uniform grid of the run:

- ``iae`` = ∫ ‖q̃‖ dt, ``ise`` = ∫ ‖q̃‖² dt over the run (trapezoidal rule);
- ``initial_error`` = ‖q̃(0)‖, ``max_error`` = max ‖q̃‖ over the whole run (with q̃(0): it
  is the initial error whenever the loop only ever reduces it; ``tail_max_error`` below is
  the peak after the transient), ``final_error`` = ‖q̃(T)‖;
- ``settling_time``: the last grid time with ‖q̃‖ ≥ 0.01 rad (after it the error stays
  below); 0 if it is never reached, ``None`` if the error is still ≥ 0.01 rad at the end;
- ``theta_settling_time``: the same for θ̂ with "within 1% of θ", i.e. the last grid time
  with max_j |θ̂_j − θ_j| / |θ_j| ≥ 0.01;
- ``max_theta_error`` = max_t max_j |θ̂_j − θ_j|.

Control effort of the torque τ of (11) (:func:`effort_metrics`): ``max_abs_tau`` =
max_t |τ_i| per joint, ``rms_tau`` = √(1/T ∫ ‖τ‖² dt), ``tau_ise`` = ∫ ‖τ‖² dt.
"""

from __future__ import annotations

import numpy as np

METRIC_KEYS = (
    "iae",
    "ise",
    "initial_error",
    "max_error",
    "settling_time",
    "final_error",
    "theta_settling_time",
    "max_theta_error",
)
ERROR_BAND = 0.01  # rad, the settling band of ‖q̃‖
THETA_BAND = 0.01  # relative, the settling band of θ̂


def settling_time(time: np.ndarray, outside: np.ndarray) -> float | None:
    """The last time at which ``outside`` holds; 0 if never, ``None`` if still at the end."""
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return 0.0
    if idx[-1] == len(time) - 1:
        return None
    return float(time[idx[-1]])


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    if len(x) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def _on_grid(
    time: np.ndarray, e: np.ndarray, theta_hat: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """time (N,), q̃ (N, n) and θ̂ (N, l) as float arrays, one row per grid point."""
    time = np.asarray(time, dtype=float)
    rows = len(time)
    return (
        time,
        np.asarray(e, float).reshape(rows, -1),
        np.asarray(theta_hat, float).reshape(rows, -1),
    )


def tracking_metrics(
    time: np.ndarray,
    e: np.ndarray,
    theta_hat: np.ndarray,
    theta: np.ndarray,
    *,
    error_band: float = ERROR_BAND,
    theta_band: float = THETA_BAND,
) -> dict:
    """The metrics of the module docstring for q̃ = ``e`` (N, n) and θ̂ (N, l) against θ (l,)."""
    time, e, theta_hat = _on_grid(time, e, theta_hat)
    theta = np.asarray(theta, dtype=float).ravel()
    err = np.linalg.norm(e, axis=1)
    theta_err = np.abs(theta_hat - theta)
    # a zero true parameter has no relative band: use the band as an absolute one there
    scale = np.where(theta != 0, np.abs(theta), 1.0)
    return {
        "iae": _trapezoid(err, time),
        "ise": _trapezoid(err**2, time),
        "initial_error": float(err[0]),
        "max_error": float(np.max(err)),
        "settling_time": settling_time(time, err >= error_band),
        "final_error": float(err[-1]),
        "theta_settling_time": settling_time(time, np.max(theta_err / scale, axis=1) >= theta_band),
        "max_theta_error": float(np.max(theta_err)),
    }


TAIL_KEYS = ("tail_rms_error", "tail_max_error", "tail_max_theta_error")
TAIL_FRACTION = 0.2  # the last 20% of the run: behaviour once λ(t) of the variant has decayed


def tail_metrics(
    time: np.ndarray,
    e: np.ndarray,
    theta_hat: np.ndarray,
    theta: np.ndarray,
    *,
    fraction: float = TAIL_FRACTION,
) -> dict:
    """The residual behaviour over the last ``fraction`` of the run (robustness studies).

    ``tail_rms_error`` = RMS of ‖q̃‖, ``tail_max_error`` = max ‖q̃‖ and
    ``tail_max_theta_error`` = max_j |θ̂_j − θ_j| over t ≥ (1 − fraction)·T.
    """
    time, e, theta_hat = _on_grid(time, e, theta_hat)
    tail = time >= (1.0 - fraction) * time[-1]
    err = np.linalg.norm(e[tail], axis=1)
    return {
        "tail_rms_error": float(np.sqrt(np.mean(err**2))),
        "tail_max_error": float(np.max(err)),
        "tail_max_theta_error": float(np.max(np.abs(theta_hat[tail] - np.ravel(theta)))),
    }


EFFORT_KEYS = ("max_abs_tau", "rms_tau", "tau_ise")


def effort_metrics(time: np.ndarray, tau: np.ndarray) -> dict:
    """Control effort of the module docstring for τ (N, n) on the grid ``time`` (N,)."""
    time = np.asarray(time, dtype=float)
    tau = np.asarray(tau, dtype=float).reshape(len(time), -1)
    square = np.sum(tau**2, axis=1)
    integral = _trapezoid(square, time)
    span = float(time[-1] - time[0]) if len(time) > 1 else 0.0
    return {
        "max_abs_tau": np.max(np.abs(tau), axis=0).tolist(),
        "rms_tau": float(np.sqrt(integral / span)) if span > 0 else float(np.sqrt(square[0])),
        "tau_ise": integral,
    }
