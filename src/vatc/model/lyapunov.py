"""The Lyapunov function V of (24), built from the model's M(q).

V(q̃, q̃̇, θ̃) = ½ q̃̇ᵀM(q)q̃̇ + α q̃̇ᵀM(q)q̃ + ½(kp + α kv) q̃ᵀq̃ + κ θ̃ᵀΓ⁻¹θ̃

with κ = 1 as printed in (24), or κ = ½ (docs/errata.md erratum 2: the form in which the
cross term of the update law (28) cancels). M is evaluated at the actual q = q_d + q̃.
"""

from __future__ import annotations

import casadi as ca

from vatc.model.dynamics import ManipulatorModel

PRINTED = "printed"
HALVED = "halved"
#: κ, the coefficient of θ̃ᵀΓ⁻¹θ̃ in V, of each form
KAPPA = {PRINTED: 1.0, HALVED: 0.5}


def lyapunov_v(model: ManipulatorModel, form: str = HALVED) -> ca.Function:
    """V of (24) as a Function.

    Inputs: q (actual joint angles), e = q̃, de = q̃̇, theta_tilde = θ̂ - θ, theta (true θ,
    which M depends on), theta0, kp, kv, alpha, gamma (diagonal of Γ). Output: V.
    ``form`` is ``"printed"`` (κ = 1) or ``"halved"`` (κ = ½).
    """
    if form not in (PRINTED, HALVED):
        raise ValueError(f"form: expected {PRINTED!r} or {HALVED!r}, got {form!r}")
    kappa = KAPPA[form]
    n, l = model.n, model.n_theta
    q, e, de = ca.SX.sym("q", n), ca.SX.sym("e", n), ca.SX.sym("de", n)
    theta_tilde, theta = ca.SX.sym("theta_tilde", l), ca.SX.sym("theta", l)
    theta0 = ca.SX.sym("theta0", model.theta0.size)
    kp, kv, alpha = ca.SX.sym("kp"), ca.SX.sym("kv"), ca.SX.sym("alpha")
    gamma = ca.SX.sym("gamma", l)
    M = model.mass_matrix(q, theta, theta0)
    v = (
        0.5 * ca.dot(de, ca.mtimes(M, de))
        + alpha * ca.dot(de, ca.mtimes(M, e))
        + 0.5 * (kp + alpha * kv) * ca.dot(e, e)
        + kappa * ca.sum1(theta_tilde**2 / gamma)
    )
    names = ["q", "e", "de", "theta_tilde", "theta", "theta0", "kp", "kv", "alpha", "gamma"]
    args = [q, e, de, theta_tilde, theta, theta0, kp, kv, alpha, gamma]
    return ca.Function(f"lyapunov_v_{form}", args, [v], names, ["V"])
