"""The CasADi Functions compiled into the FMUs, and their C code.

Everything here is built from the core's symbolic expressions; nothing is re-derived:

- controller outputs: τ of (11) from ``AdaptiveLaw.control_law``, λ(t) from
  ``lambda_expression``, the reference from ``Trajectory.position`` (sine–cosine with
  symbolic amplitude and ω) or the reference inputs;
- controller step: one RK4 step of the update law (12)/(28) (``AdaptiveLaw.update_law``),
  with the inputs of the communication point extrapolated to first order over the step
  (q + τ q̇, q_d + τ q̇_d + ½ τ² q̈_d; ``extrapolate_inputs = false`` holds them instead) and the
  built-in reference evaluated exactly at each RK4 stage;
- plant dynamics: M(q) and the right-hand side τ + d(t) − C(q, q̇) q̇ − g(q) of (1), with the
  disturbance d(t) = amplitude ⊙ sin(ω t); the plant's model file solves M q̈ = rhs by
  Cholesky and integrates by RK4 in C (no symbolic M⁻¹, so the code stays small for any n).

The C layer (templates/) calls each step ``max(n_substeps, ceil(h / max_step))`` times per
communication step h. The argument order of every Function is one of the lists below; the
builder generates their indices into config.h (``CTRL_OUT_ARG_q``), which the C files use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from vatc.control import AdaptiveLaw, Trajectory, lambda_expression
from vatc.fmu_build import variables
from vatc.model import ManipulatorModel, model_of
from vatc.model.spatial import Arm

#: The controller's input blocks (its I/O table): its outputs can depend on them at the same
#: instant.
FEEDTHROUGH_INPUTS = [p.name for p in variables.CONTROLLER_IO if p.causality == "input"]
# Both controller Functions take, after their time arguments, the inputs and the built-in
# reference (its switch, amplitude and ω).
_INPUTS = " ".join(FEEDTHROUGH_INPUTS) + " builtin amplitude omega"
#: Inputs and outputs of the Functions, in the order the C model files pass them.
CTRL_OUT_INPUTS = f"t {_INPUTS} theta_hat theta0 kp kv alpha lambda_abp".split()
#: The controller's outputs that are the step Function's state, not vatc_ctrl_out's results.
CTRL_STATES = ("theta_hat",)
CTRL_STEP_INPUTS = (
    f"t0 tau0 h extrapolate {_INPUTS} theta_hat theta_anchor theta0 alpha gamma lambda_abp"
).split()
PLANT_INPUTS = "t x tau params dist_amplitude dist_omega".split()
PLANT_OUTPUTS = ["M", "rhs"]
#: Step Function results.
CTRL_STEP_OUTPUTS = ["theta_hat_next"]


def ctrl_out_outputs() -> list[str]:
    """The results of vatc_ctrl_out: the controller's outputs in its I/O table
    (``variables.CONTROLLER_IO``, read when called) but the state θ̂, in the table's order."""
    return [
        p.name
        for p in variables.CONTROLLER_IO
        if p.causality == "output" and p.name not in CTRL_STATES
    ]


def sine_cosine_reference(n: int) -> ca.Function:
    """Function (t, amplitude, omega) -> (q_d, q̇_d, q̈_d) of the built-in reference.

    Uses ``Trajectory.position`` itself (the dataclass holds symbols in place of the numbers),
    so the formula q_d,i = A_i sin(ω t + φ_i) lives only in the core; the derivatives are
    exact (``casadi.jacobian``), as in ``Trajectory.function``.
    """
    t, amplitude, omega = ca.SX.sym("t"), ca.SX.sym("amplitude", n), ca.SX.sym("omega")
    traj = Trajectory(
        "sine_cosine", n, (("amplitude", tuple(amplitude[i] for i in range(n))), ("omega", omega))
    )
    qd = traj.position(t)
    dqd = ca.jacobian(qd, t)
    return ca.Function(
        "sine_cosine_reference",
        [t, amplitude, omega],
        [qd, dqd, ca.jacobian(dqd, t)],
        ["t", "amplitude", "omega"],
        ["q_ref", "dq_ref", "ddq_ref"],
    )


def rk4(f: Callable[[ca.SX, ca.SX], ca.SX], t: ca.SX, x: ca.SX, h: ca.SX) -> ca.SX:
    """One classical Runge–Kutta step of ẋ = f(t, x)."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class ControllerFunctions:
    """The controller FMU's two Functions for one model."""

    model: ManipulatorModel

    @cached_property
    def law(self) -> AdaptiveLaw:
        return AdaptiveLaw(self.model)

    def _sym(self) -> dict[str, ca.SX]:
        n, l = self.model.n, self.model.n_theta
        sx = ca.SX.sym
        sizes = {
            "q": n,
            "dq": n,
            "q_ref": n,
            "dq_ref": n,
            "ddq_ref": n,
            "amplitude": n,
            "theta_hat": l,
            "theta_anchor": l,
            "gamma": l,
            "theta0": self.model.theta0.size,
            "lambda_abp": 3,
        }
        names = set(CTRL_OUT_INPUTS) | set(CTRL_STEP_INPUTS)
        return {k: sx(k, sizes.get(k, 1)) for k in names}

    def _reference(
        self, s: dict[str, ca.SX], t: ca.SX, tau: ca.SX | float
    ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(q_d, q̇_d, q̈_d) at t: built-in sine–cosine or the inputs extrapolated by tau."""
        n = self.model.n
        qb, dqb, ddqb = sine_cosine_reference(n)(t, s["amplitude"], s["omega"])
        qi = s["q_ref"] + tau * s["dq_ref"] + tau**2 / 2 * s["ddq_ref"]
        dqi = s["dq_ref"] + tau * s["ddq_ref"]
        pick = s["builtin"] > 0.5
        return (
            ca.if_else(pick, qb, qi),
            ca.if_else(pick, dqb, dqi),
            ca.if_else(pick, ddqb, s["ddq_ref"]),
        )

    @cached_property
    def outputs(self) -> ca.Function:
        """(t, inputs, θ̂, parameters) -> the outputs of :func:`ctrl_out_outputs`, by name from
        τ of (11), q̃ (``e``), q̃̇ (``de``), s = q̃̇ + α q̃ and λ(t)."""
        s = self._sym()
        q_ref, dq_ref, ddq_ref = self._reference(s, s["t"], 0)
        tau, e, de, filtered = self.law.control_law(
            s["q"], s["dq"], q_ref, dq_ref, ddq_ref, s["theta_hat"], s["theta0"],
            s["kp"], s["kv"], s["alpha"],
        )  # fmt: skip
        abp = s["lambda_abp"]
        lam = lambda_expression(s["t"], abp[0], abp[1], abp[2])
        given = {"tau": tau, "e": e, "de": de, "s": filtered, "lambda": lam}
        names = ctrl_out_outputs()
        unknown = [k for k in names if k not in given]
        if unknown:
            raise ValueError(
                f"controller outputs {unknown}: the law gives {', '.join(given)} (and the state "
                f"{', '.join(CTRL_STATES)})"
            )
        return ca.Function(
            "vatc_ctrl_out",
            [s[k] for k in CTRL_OUT_INPUTS],
            [ca.densify(given[k]) for k in names],
            CTRL_OUT_INPUTS,
            names,
        )

    @cached_property
    def step(self) -> ca.Function:
        """One RK4 step of θ̂̇ of (12)/(28) from t0 + tau0 to t0 + tau0 + h.

        The inputs belong to the communication point t0; at t0 + τ they are extrapolated
        (``extrapolate`` = 1) or held (0).
        """
        s = self._sym()
        k = s["extrapolate"]

        def f(tau: ca.SX, theta_hat: ca.SX) -> ca.SX:
            t = s["t0"] + tau
            q_ref, dq_ref, ddq_ref = self._reference(s, t, k * tau)
            dtheta, _ = self.law.update_law(
                t, s["q"] + k * tau * s["dq"], s["dq"], q_ref, dq_ref, ddq_ref, theta_hat,
                s["theta_anchor"], s["theta0"], s["alpha"], s["gamma"],
                s["lambda_abp"][0], s["lambda_abp"][1], s["lambda_abp"][2],
            )  # fmt: skip
            return dtheta

        nxt = rk4(f, s["tau0"], s["theta_hat"], s["h"])
        return ca.Function(
            "vatc_theta_rk4",
            [s[k] for k in CTRL_STEP_INPUTS],
            [ca.densify(nxt)],
            CTRL_STEP_INPUTS,
            CTRL_STEP_OUTPUTS,
        )

    def elementwise_dependencies(self, output: str) -> list[list[tuple[str, int]]]:
        """For each element of ``output``: the (input block, 0-based index) it depends on."""
        s = self._sym()
        out = self.outputs(**{k: s[k] for k in CTRL_OUT_INPUTS})[output]
        rows: list[list[tuple[str, int]]] = [[] for _ in range(out.numel())]
        for k in FEEDTHROUGH_INPUTS:
            jac = ca.jacobian(out, s[k]).sparsity()
            for r, c in zip(*jac.get_triplet(), strict=True):
                rows[r].append((k, c))
        return rows


@dataclass
class PlantFunctions:
    """The plant FMU's dynamics for one arm (true parameters as inputs, by name)."""

    description: Arm

    @cached_property
    def model(self) -> ManipulatorModel:
        return model_of(self.description)

    @cached_property
    def dynamics(self) -> ca.Function:
        """(t, x, τ, params, amplitude, ω) -> (M(q), τ + d(t) − C(q, q̇) q̇ − g(q)) of (1)."""
        d = self.description
        n = d.n
        names = d.parameter_names()
        sx = ca.SX.sym
        t, x, tau = sx("t"), sx("x", 2 * n), sx("tau", n)
        params, amp, omega = sx("params", len(names)), sx("dist_amplitude", n), sx("dist_omega")
        theta = ca.vertcat(*[params[names.index(p)] for p in d.unknown])
        theta0 = ca.vertcat(*[params[names.index(p)] for p in d.known_names()])
        q, dq = x[:n], x[n:]
        bias = self.model.inverse_dynamics(q, dq, ca.SX.zeros(n), theta, theta0)  # C q̇ + g
        rhs = tau + amp * ca.sin(omega * t) - bias
        return ca.Function(
            "vatc_plant_dynamics",
            [t, x, tau, params, amp, omega],
            [ca.densify(self.model.mass_matrix(q, theta, theta0)), ca.densify(rhs)],
            PLANT_INPUTS,
            PLANT_OUTPUTS,
        )


def generate_c(functions: list[ca.Function]) -> tuple[str, dict[str, int]]:
    """C source of ``functions`` (CasADi CodeGenerator) and the largest work sizes."""
    # with_export: every Function is CASADI_SYMBOL_EXPORT, which fmu.c defines as static
    cg = ca.CodeGenerator(
        "casadi_functions.c", {"with_header": False, "with_export": True, "casadi_int": "int"}
    )
    for f in functions:
        cg.add(f)
    sizes = {
        "SZ_ARG": max(f.sz_arg() for f in functions),
        "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions),
        "SZ_W": max(f.sz_w() for f in functions),
    }
    return cg.dump(), sizes
