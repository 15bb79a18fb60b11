"""Reference trajectories q_d(t) with exact derivatives (assumption A.1).

Each trajectory is a CasADi expression in t; q̇_d and q̈_d are its exact derivatives
(``casadi.jacobian``), so the controller's Φ_d = Φ(q̈_d, q̇_d, q_d) uses no finite
differences.

- ``sine_cosine``: q_d,i = A_i sin(ω t + φ_i) with φ = (0, π/2, 0, π/2, ...), i.e. the paper's
  q_d = (A sin ωt, A cos ωt) for two joints (docs/errata.md).
- ``sine``: one sine per joint, q_d,i = o_i + A_i sin(ω_i t + φ_i), with the amplitude A,
  offset o, angular frequency ω (rad/s) and phase φ (rad) each a number (every joint) or a
  vector of n; for the arms of any n (e.g. about a URDF arm's home pose o).
- ``setpoint``: a constant q_d.
- ``quintic``: a rest-to-rest quintic move from ``q_start`` to ``q_end`` over ``duration``
  seconds, starting at ``start_time``, holding the end point afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from vatc.errors import VatcInputError
from vatc.validate import number, numbers

KINDS = ("sine_cosine", "sine", "setpoint", "quintic")
_SINE_DEFAULTS = {"offset": 0.0, "phase": 0.0}
_KEYS = {
    "sine_cosine": {"kind", "amplitude", "omega"},
    "sine": {"kind", "amplitude", "omega", "offset", "phase"},
    "setpoint": {"kind", "q"},
    "quintic": {"kind", "q_start", "q_end", "duration", "start_time"},
}


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory for ``n`` joints; ``params`` holds the kind's numbers."""

    kind: str
    n: int
    params: tuple  # sorted (key, value) pairs, hashable

    @classmethod
    def sine_cosine(
        cls, amplitude: float | Sequence[float], omega: float, n: int = 2
    ) -> Trajectory:
        """q_d = (A sin ωt, A cos ωt, ...): the paper's reference."""
        amp = numbers(amplitude, "trajectory.amplitude", n, scalar_ok=True)
        omega = number(omega, "trajectory.omega", nonneg=True)
        return cls("sine_cosine", n, (("amplitude", amp), ("omega", omega)))

    @classmethod
    def sine(
        cls,
        amplitude: float | Sequence[float],
        omega: float | Sequence[float],
        n: int,
        offset: float | Sequence[float] = 0.0,
        phase: float | Sequence[float] = 0.0,
    ) -> Trajectory:
        """q_d,i = o_i + A_i sin(ω_i t + φ_i); each of A, ω, o, φ a number or n numbers."""
        values = {
            "amplitude": numbers(amplitude, "trajectory.amplitude", n, scalar_ok=True),
            "offset": numbers(offset, "trajectory.offset", n, scalar_ok=True),
            "omega": numbers(omega, "trajectory.omega", n, scalar_ok=True),
            "phase": numbers(phase, "trajectory.phase", n, scalar_ok=True),
        }
        for w in values["omega"]:
            number(w, "trajectory.omega", nonneg=True)
        return cls("sine", n, tuple(sorted(values.items())))

    @classmethod
    def setpoint(cls, q: Sequence[float]) -> Trajectory:
        """A constant reference."""
        qv = numbers(q, "trajectory.q", len(q) if isinstance(q, Sequence) else 0)
        return cls("setpoint", len(qv), (("q", qv),))

    @classmethod
    def quintic(
        cls,
        q_start: Sequence[float],
        q_end: Sequence[float],
        duration: float,
        start_time: float = 0.0,
    ) -> Trajectory:
        """A rest-to-rest quintic move."""
        n = len(q_start)
        return cls(
            "quintic",
            n,
            (
                ("duration", number(duration, "trajectory.duration", positive=True)),
                ("q_end", numbers(q_end, "trajectory.q_end", n)),
                ("q_start", numbers(q_start, "trajectory.q_start", n)),
                ("start_time", number(start_time, "trajectory.start_time", nonneg=True)),
            ),
        )

    @classmethod
    def from_mapping(cls, data: Mapping, n: int) -> Trajectory:
        """From a scenario's ``[trajectory]`` table, for an arm of ``n`` joints."""
        if not isinstance(data, Mapping):
            raise VatcInputError("trajectory", "a table with kind and its values", data)
        kind = data.get("kind")
        if kind not in KINDS:
            raise VatcInputError("trajectory.kind", "one of " + ", ".join(KINDS), kind)
        for key in data:
            if key not in _KEYS[kind]:
                raise VatcInputError(
                    f"trajectory.{key}", f"one of {', '.join(sorted(_KEYS[kind]))}", key
                )
        for key in _KEYS[kind] - {"kind", "start_time", *_SINE_DEFAULTS}:
            if key not in data:
                raise VatcInputError(f"trajectory.{key}", "a value (missing)")
        # One constructor per kind builds the params tuple; here only the size n is imposed.
        if kind == "sine_cosine":
            return cls.sine_cosine(data["amplitude"], data["omega"], n)
        if kind == "sine":
            extra = {k: data.get(k, v) for k, v in _SINE_DEFAULTS.items()}
            return cls.sine(data["amplitude"], data["omega"], n, **extra)
        if kind == "setpoint":
            return cls.setpoint(numbers(data["q"], "trajectory.q", n))
        return cls.quintic(
            numbers(data["q_start"], "trajectory.q_start", n),
            data["q_end"],
            data["duration"],
            data.get("start_time", 0.0),
        )

    def to_mapping(self) -> dict:
        """The ``[trajectory]`` table (inverse of :meth:`from_mapping`)."""
        out: dict = {"kind": self.kind}
        for key, value in self.params:
            out[key] = list(value) if isinstance(value, tuple) else value
        return out

    def get(self, key: str) -> float | tuple[float, ...]:
        """One of the kind's numbers, e.g. ``get("omega")``."""
        return dict(self.params)[key]

    def position(self, t: ca.SX | ca.MX | float) -> ca.SX | ca.MX | ca.DM:
        """q_d(t) as a CasADi expression of the scalar t (SX, MX or float)."""
        p = dict(self.params)
        if self.kind == "sine_cosine":
            amp, omega = p["amplitude"], p["omega"]
            return ca.vertcat(
                *[
                    amp[i] * ca.sin(omega * t + (math.pi / 2 if i % 2 else 0.0))
                    for i in range(self.n)
                ]
            )
        if self.kind == "sine":
            return ca.vertcat(
                *[
                    p["offset"][i] + p["amplitude"][i] * ca.sin(p["omega"][i] * t + p["phase"][i])
                    for i in range(self.n)
                ]
            )
        if self.kind == "setpoint":
            return ca.DM(p["q"]) + 0 * t
        tau = (t - p["start_time"]) / p["duration"]
        tau = ca.fmin(ca.fmax(tau, 0), 1)  # hold the ends: rest before and after the move
        shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        q0, q1 = ca.DM(p["q_start"]), ca.DM(p["q_end"])
        return q0 + (q1 - q0) * shape

    @cached_property
    def function(self) -> ca.Function:
        """Function ``reference(t) -> (q_ref, dq_ref, ddq_ref)``, exact derivatives."""
        t = ca.SX.sym("t")
        qd = self.position(t)
        dqd = ca.jacobian(qd, t)
        ddqd = ca.jacobian(dqd, t)
        return ca.Function("reference", [t], [qd, dqd, ddqd], ["t"], ["q_ref", "dq_ref", "ddq_ref"])

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) at time t as arrays."""
        qd, dqd, ddqd = self.function(t)
        return (np.array(qd).ravel(), np.array(dqd).ravel(), np.array(ddqd).ravel())

    def speed_bounds(self, horizon: float, samples: int = 20001) -> tuple[float, float]:
        """(sup ‖q̇_d‖, sup ‖q̈_d‖) over [0, horizon].

        Closed form for a two-joint ``sine_cosine``: A ω and A ω² with A = max |A_i|, since
        ‖q̇_d‖² = ω²(A_1² cos² ωt + A_2² sin² ωt) (docs/errata.md: A ω for equal amplitudes). A dense
        sample otherwise (the quintic's peaks are at known fractions of the move, which a fine
        grid hits to within its spacing).
        """
        p = dict(self.params)
        if self.kind == "setpoint":
            return 0.0, 0.0
        if self.kind == "sine_cosine" and self.n == 2:
            a1, a2 = p["amplitude"]
            w = p["omega"]
            amax = max(abs(a1), abs(a2))
            return amax * w, amax * w * w
        ts = np.linspace(0.0, horizon, samples)
        f = self.function.map(samples)
        _, dqd, ddqd = f(ts.reshape(1, -1))
        return (
            float(np.max(np.linalg.norm(np.array(dqd), axis=0))),
            float(np.max(np.linalg.norm(np.array(ddqd), axis=0))),
        )
