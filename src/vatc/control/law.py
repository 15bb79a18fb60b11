"""The control law (11) and the update law (12) as CasADi Functions.

- (11): τ = Λ(q̈_d, q̇_d, q_d, θ0) − Kp q̃ − Kv q̃̇ + Φ_d θ̂,  Φ_d = Φ(q̈_d, q̇_d, q_d),
  with Kp = kp I, Kv = kv I (13).
- (12) in differential form (28), with s = q̃̇ + α q̃ (NOTES.md):
  θ̂̇ = −λ(t)(θ̂ − θ̂_anchor) − Γ Φ_dᵀ s, where θ̂_anchor = θ̂(0) for the variant law and
  0 for σ-modification; λ(t) = a e^(−b t) (t+1)^(−p) (:mod:`vatc.control.schedules`).

Both are built from the model's ``regressor`` and ``known_part``; nothing is copied by hand.
The same Functions are code-generated into the controller FMU.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca

from vatc.control.schedules import lambda_expression
from vatc.model.dynamics import ManipulatorModel

# Input and output names of the two Functions, in signature order (the FMU code relies on it).
CONTROL_INPUTS = "q dq q_ref dq_ref ddq_ref theta_hat theta0 kp kv alpha".split()
CONTROL_OUTPUTS = "tau e de s".split()
UPDATE_INPUTS = (
    "t q dq q_ref dq_ref ddq_ref theta_hat theta_anchor theta0 alpha gamma "
    "lambda_a lambda_b lambda_p"
).split()
UPDATE_OUTPUTS = ["dtheta_hat", "lambda"]


class AdaptiveLaw:
    """The controller (11)–(12) of one model, as two Functions.

    ``control_law``: (q, dq, q_ref, dq_ref, ddq_ref, theta_hat, theta0, kp, kv, alpha)
    -> (tau, e, de, s).

    ``update_law``: (t, q, dq, q_ref, dq_ref, ddq_ref, theta_hat, theta_anchor, theta0, alpha,
    gamma, lambda_a, lambda_b, lambda_p) -> (dtheta_hat, lambda).
    """

    def __init__(self, model: ManipulatorModel) -> None:
        self.model = model

    @cached_property
    def _symbols(self) -> dict:
        n, l = self.model.n, self.model.n_theta
        sx = ca.SX.sym
        return {
            "t": sx("t"),
            "q": sx("q", n),
            "dq": sx("dq", n),
            "q_ref": sx("q_ref", n),
            "dq_ref": sx("dq_ref", n),
            "ddq_ref": sx("ddq_ref", n),
            "theta_hat": sx("theta_hat", l),
            "theta_anchor": sx("theta_anchor", l),
            "theta0": sx("theta0", self.model.theta0.size),
            "kp": sx("kp"),
            "kv": sx("kv"),
            "alpha": sx("alpha"),
            "gamma": sx("gamma", l),
            "lambda_a": sx("lambda_a"),
            "lambda_b": sx("lambda_b"),
            "lambda_p": sx("lambda_p"),
        }

    def _errors(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        s = self._symbols
        e = s["q"] - s["q_ref"]
        de = s["dq"] - s["dq_ref"]
        phi_d = self.model.regressor(s["ddq_ref"], s["dq_ref"], s["q_ref"], s["theta0"])
        return e, de, de + s["alpha"] * e, phi_d

    @cached_property
    def control_law(self) -> ca.Function:
        """τ of (11) and the errors q̃, q̃̇, s."""
        s = self._symbols
        e, de, filtered, phi_d = self._errors()
        lam_d = self.model.known_part(s["ddq_ref"], s["dq_ref"], s["q_ref"], s["theta0"])
        tau = lam_d - s["kp"] * e - s["kv"] * de + ca.mtimes(phi_d, s["theta_hat"])
        return ca.Function(
            "control_law",
            [s[k] for k in CONTROL_INPUTS],
            [tau, e, de, filtered],
            CONTROL_INPUTS,
            CONTROL_OUTPUTS,
        )

    @cached_property
    def update_law(self) -> ca.Function:
        """θ̂̇ of (12)/(28) and λ(t)."""
        s = self._symbols
        _, _, filtered, phi_d = self._errors()
        lam = lambda_expression(s["t"], s["lambda_a"], s["lambda_b"], s["lambda_p"])
        dtheta = -lam * (s["theta_hat"] - s["theta_anchor"]) - s["gamma"] * ca.mtimes(
            phi_d.T, filtered
        )
        return ca.Function(
            "update_law",
            [s[k] for k in UPDATE_INPUTS],
            [dtheta, lam],
            UPDATE_INPUTS,
            UPDATE_OUTPUTS,
        )
