"""The control law (11) and the update law (12) as CasADi Functions.

- (11): τ = Λ(q̈_d, q̇_d, q_d, θ0) − Kp q̃ − Kv q̃̇ + Φ_d θ̂,  Φ_d = Φ(q̈_d, q̇_d, q_d),
  with Kp = kp I, Kv = kv I (13).
- (12) in differential form (28), with s = q̃̇ + α q̃ (docs/errata.md):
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
        """q̃, q̃̇, s = q̃̇ + α q̃ and Φ_d = Φ(q̈_d, q̇_d, q_d), in the Functions' symbols."""
        sym = self._symbols
        e = sym["q"] - sym["q_ref"]
        de = sym["dq"] - sym["dq_ref"]
        phi_d = self.model.regressor(sym["ddq_ref"], sym["dq_ref"], sym["q_ref"], sym["theta0"])
        return e, de, de + sym["alpha"] * e, phi_d

    @cached_property
    def control_law(self) -> ca.Function:
        """τ of (11) and the errors q̃, q̃̇, s."""
        sym = self._symbols
        e, de, s, phi_d = self._errors()
        lam_d = self.model.known_part(sym["ddq_ref"], sym["dq_ref"], sym["q_ref"], sym["theta0"])
        tau = lam_d - sym["kp"] * e - sym["kv"] * de + ca.mtimes(phi_d, sym["theta_hat"])
        return ca.Function(
            "control_law",
            [sym[k] for k in CONTROL_INPUTS],
            [tau, e, de, s],
            CONTROL_INPUTS,
            CONTROL_OUTPUTS,
        )

    @cached_property
    def update_law(self) -> ca.Function:
        """θ̂̇ of (12)/(28) and λ(t)."""
        sym = self._symbols
        _, _, s, phi_d = self._errors()
        lam = lambda_expression(sym["t"], sym["lambda_a"], sym["lambda_b"], sym["lambda_p"])
        dtheta = -lam * (sym["theta_hat"] - sym["theta_anchor"]) - sym["gamma"] * ca.mtimes(
            phi_d.T, s
        )
        return ca.Function(
            "update_law",
            [sym[k] for k in UPDATE_INPUTS],
            [dtheta, lam],
            UPDATE_INPUTS,
            UPDATE_OUTPUTS,
        )
