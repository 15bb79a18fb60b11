"""The controller (11)-(12) as a pythonfmu FMU: the benchmarks' peer of the native one.

Benchmark-only (pythonfmu is the ``bench`` extra). The slave evaluates, in Python, the same
CasADi Functions the native controller FMU compiles (``vatc.fmu_build.codegen``:
``ControllerFunctions.outputs``, and ``.step``, one RK4 step of (28) with the inputs of the
communication point extrapolated to first order), so both builds compute the same numbers.
Its inputs and outputs have the native FMU's names and value references (q, dq, q_ref,
dq_ref, ddq_ref; tau, theta_hat, e, s, lambda); it has no parameters: the scenario's values
are fixed when it is built.

    build_pythonfmu_controller("paper", folder, builtin_reference=True) -> folder/<id>.fmu
"""

from __future__ import annotations

from pathlib import Path

MODEL_IDENTIFIER = "vatc_controller_py"

SLAVE = '''
"""The controller (11)-(12) as a pythonfmu slave (benchmark only): the CasADi Functions of
the native controller FMU, evaluated in Python."""
import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from vatc.fmu_build.codegen import ControllerFunctions
from vatc.model import ManipulatorModel
from vatc.scenarios import load_scenario

SCENARIO = @SCENARIO@
# 1.0: the built-in sine-cosine reference (the reference inputs are ignored); 0.0: the inputs
BUILTIN = @BUILTIN@


class @MODEL_IDENTIFIER@(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        sc = load_scenario(SCENARIO)
        fns = ControllerFunctions(ManipulatorModel(sc.model))
        self._out, self._step = fns.outputs, fns.step
        n, l = self.n, self.l = sc.model.n, sc.model.n_theta
        self.u = np.zeros(5 * n)
        self.y = np.zeros(3 * n + l + 1)
        self.theta_hat = np.array(sc.theta_hat0, dtype=float)
        self.theta0 = np.array(sc.model.theta0())
        sched, traj = sc.lambda_schedule, sc.trajectory
        sine = traj.kind == "sine_cosine"
        self.p = dict(kp=sc.kp, kv=sc.kv, alpha=sc.alpha, gamma=np.array(sc.gamma),
                      abp=np.array(sched.coefficients()),
                      amp=np.array(traj.get("amplitude") if sine else (0.0,) * n),
                      omega=traj.get("omega") if sine else 0.0)
        self.anchor = sched.anchor(self.theta_hat)  # theta_hat(0), or 0 for sigma-modification
        self.time, self.dirty = 0.0, True
        for b, block in enumerate(["q", "dq", "q_ref", "dq_ref", "ddq_ref"]):
            for i in range(n):
                k = b * n + i
                self.register_variable(Real(
                    f"{block}[{i + 1}]", causality=Fmi2Causality.input,
                    variability=Fmi2Variability.continuous, start=0.0,
                    getter=lambda k=k: self.u[k], setter=lambda v, k=k: self._set(k, v)))
        outs = ([f"tau[{i + 1}]" for i in range(n)]
                + [f"theta_hat[{j + 1}]" for j in range(l)]
                + [f"e[{i + 1}]" for i in range(n)]
                + [f"s[{i + 1}]" for i in range(n)] + ["lambda"])
        for k, name in enumerate(outs):
            self.register_variable(Real(
                name, causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous, getter=lambda k=k: self._get(k)))

    def _set(self, k, v):
        self.u[k] = v
        self.dirty = True

    def _blocks(self):
        n = self.n
        return [self.u[b * n:(b + 1) * n] for b in range(5)]

    def _get(self, k):
        # outputs computed lazily, once per change of inputs or state (as the native FMU)
        if self.dirty:
            n, l, p = self.n, self.l, self.p
            tau, e, s, lam = self._out(self.time, *self._blocks(), BUILTIN, p["amp"],
                                       p["omega"], self.theta_hat, self.theta0, p["kp"],
                                       p["kv"], p["alpha"], p["abp"])
            self.y[:n] = np.asarray(tau).ravel()
            self.y[n:n + l] = self.theta_hat
            self.y[n + l:2 * n + l] = np.asarray(e).ravel()
            self.y[2 * n + l:3 * n + l] = np.asarray(s).ravel()
            self.y[-1] = float(lam)
            self.dirty = False
        return self.y[k]

    def do_step(self, current_time, step_size):
        p = self.p
        self.theta_hat = np.asarray(self._step(
            current_time, 0.0, step_size, 1.0, *self._blocks(), BUILTIN, p["amp"], p["omega"],
            self.theta_hat, self.anchor, self.theta0, p["alpha"], p["gamma"], p["abp"]
        )).ravel()
        self.time = current_time + step_size
        self.dirty = True
        return True
'''


def build_pythonfmu_controller(scenario: str, folder: Path, *, builtin_reference: bool) -> Path:
    """Build the pythonfmu controller of ``scenario`` (a name or path) into ``folder``.

    ``builtin_reference``: as the native FMU's parameter of that name (True: the built-in
    sine–cosine reference; False: the q_ref, dq_ref, ddq_ref inputs). Returns the .fmu path.
    """
    from pythonfmu.builder import FmuBuilder

    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{MODEL_IDENTIFIER}.py"
    source = (
        SLAVE.replace("@SCENARIO@", repr(str(scenario)))
        .replace("@BUILTIN@", repr(1.0 if builtin_reference else 0.0))
        .replace("@MODEL_IDENTIFIER@", MODEL_IDENTIFIER)
    )
    script.write_text(source, encoding="utf-8")
    return Path(FmuBuilder.build_FMU(script, dest=folder))
