"""The variables of the two FMUs: one list of :class:`Variable` per FMU.

This list is the single source for ``modelDescription.xml`` (:mod:`.model_description`), the
generated ``config.h`` the C layer checks every call against (:mod:`.config_header`) and
the variable tables of ``docs/fmu.md`` (:mod:`.markdown`). Scenario values become the start
values of the parameters; physical bounds become ``min``/``max``; what the FMU was built
from (:func:`built_from`) is carried in the XML and in ``resources/``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

from vatc import __version__
from vatc.control.schedules import KIND_CODES as LAMBDA_KIND_CODES
from vatc.errors import VatcInputError
from vatc.fmu_build.names import MAX_IDENTIFIER, c_identifier, xml_text
from vatc.model.spatial import Arm, SpatialArmDescription, spatial_parameter_info
from vatc.scenarios import Scenario

#: FMI unit name -> SI base-unit exponents (FMI 2.0 section 2.2.2).
UNITS = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "1/s": {"s": -1},
    "s": {"s": 1},
}
#: Unit of a dynamic parameter by its field name (ArmDescription naming: m1, l1, lc1, I1,
#: and for a link parametrised by base parameters mlc1, J1).
PARAMETER_UNITS = {"m": "kg", "l": "m", "lc": "m", "I": "kg.m2", "mlc": "kg.m", "J": "kg.m2"}
#: Physical lower bound (min) of a dynamic parameter by its field name: masses, lengths and
#: inertias are not negative (lc and m·lc may be, for a centre of mass behind the joint).
PARAMETER_MIN = {"m": 0.0, "l": 0.0, "I": 0.0, "J": 0.0}
PARAMETER_TEXT = {
    "m": "mass of link {i}",
    "l": "length of link {i}",
    "lc": "distance from joint {i} to the centre of mass of link {i}",
    "I": "inertia of link {i} about its centre of mass",
    "mlc": "first moment m{i}·lc{i} of link {i} about joint {i}",
    "J": "inertia of link {i} about joint {i}",
}
LAMBDA_KIND_TYPE = "LambdaKind"
#: Most RK4 sub-steps of one communication step (the bound on a step's work).
MAX_SUBSTEPS = 100000
#: The plant's default max_step is the scenario's step over this (RK4 at 0.25 ms at 1 ms).
PLANT_STEPS_PER_STEP = 4


@dataclass(frozen=True)
class Variable:
    """One FMI ScalarVariable. ``block`` groups the elements of an array (q[1], q[2], ...)."""

    name: str
    type: str  # Real, Integer, Boolean, Enumeration
    causality: str  # parameter, input, output
    description: str
    start: float | int | bool | None = None
    unit: str | None = None
    block: str = ""
    minimum: float | int | None = None
    maximum: float | int | None = None
    value_reference: int = -1
    #: the description of the whole block (an FMI 3.0 array), "" for a scalar
    block_description: str = ""

    @property
    def variability(self) -> str:
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    @property
    def initial(self) -> str | None:
        return "calculated" if self.causality == "output" else None

    @property
    def api_type(self) -> str:
        """The fmi2Get/Set family: Enumerations go through fmi2GetInteger."""
        return "Integer" if self.type == "Enumeration" else self.type


@dataclass
class FmuSpec:
    """What one FMU declares: identifiers, variables, feedthrough, default experiment."""

    model_identifier: str
    model_name: str
    description: str
    variables: list[Variable]
    #: output name -> names of the inputs it depends on at the same instant
    dependencies: dict[str, list[str]] = field(default_factory=dict)
    default_experiment: tuple[float, float, float] = (0.0, 1.0, 1e-3)
    #: what the FMU was built from (:func:`built_from`): checked by ``vatc cosim``
    built_from: dict = field(default_factory=dict)
    #: C name -> (first variable, count): runs of consecutive Reals the model file passes to
    #: CasADi as one vector (e.g. theta0 = the known parameters in ``known_names`` order)
    groups: dict[str, tuple[str, int]] = field(default_factory=dict)

    def by_name(self) -> dict[str, Variable]:
        return {v.name: v for v in self.variables}

    def of_type(self, api_type: str) -> list[Variable]:
        return [v for v in self.variables if v.api_type == api_type]


class _Kind(TypedDict):
    """The keywords a group of variables shares: FMI type and causality."""

    type: str
    causality: str


def _array(
    block: str,
    size: int,
    description: str,
    starts: Sequence[float | int | bool] | None = None,
    units: Sequence[str | None] | None = None,
    of: Sequence[str] | None = None,
    unit: str | None = None,
    **kw: Any,
) -> list[Variable]:
    """block[1] … block[size]. ``description`` is formatted with i (1-based) and p = of[i - 1]
    (e.g. the unknown parameter of theta_hat[i]); ``starts`` and ``units`` are per element,
    ``unit`` is that of every element when ``units`` is not given."""
    whole = description.format(i="_i", p=None if of is None else ", ".join(of))
    return [
        Variable(
            name=f"{block}[{i}]",
            block=block,
            block_description=whole,
            description=description.format(i=i, p=None if of is None else of[i - 1]),
            start=None if starts is None else starts[i - 1],
            unit=unit if units is None else units[i - 1],
            **kw,
        )
        for i in range(1, size + 1)
    ]


def _scalar(name: str, **kw: Any) -> Variable:
    return Variable(name=name, block=name, **kw)


def _switch(name: str, start: bool, description: str) -> Variable:
    """A Boolean parameter."""
    return _scalar(
        name, type="Boolean", causality="parameter", start=start, description=description
    )


def _integration(start: int, max_step: float, of_what: str) -> list[Variable]:
    """n_substeps (Integer, 1 … 100000) and max_step (s): the RK4 steps of ``of_what`` per
    communication step h are max(n_substeps, ceil(h / max_step)), at most 100000."""
    return [
        _scalar(
            "n_substeps",
            type="Integer",
            causality="parameter",
            start=start,
            minimum=1,
            maximum=MAX_SUBSTEPS,
            description=f"least number of RK4 steps of {of_what} per communication step",
        ),
        _scalar(
            "max_step",
            type="Real",
            causality="parameter",
            start=float(max_step),
            unit="s",
            minimum=1e-9,
            maximum=1.0,
            description=f"longest RK4 step of {of_what}: a communication step h is cut into "
            f"max(n_substeps, ceil(h / max_step)) steps (at most {MAX_SUBSTEPS}; "
            "a longer h is discarded)",
        ),
    ]


def _unit_text(name: str) -> tuple[str, str, float | None]:
    """(unit, text, physical minimum) of a parameter: a planar arm's names, or a URDF body's
    ``mc{k}_x``, ``I{k}_zz`` (no bound: first moments and products of inertia take any sign)."""
    spatial = spatial_parameter_info(name)
    if spatial is not None:
        return (*spatial, None)
    field_name = name.rstrip("0123456789")
    i = name[len(field_name) :]
    return (
        PARAMETER_UNITS[field_name],
        PARAMETER_TEXT[field_name].format(i=i),
        PARAMETER_MIN.get(field_name),
    )


def _parameter(name: str, value: float, role: str) -> Variable:
    unit, text, minimum = _unit_text(name)
    return _scalar(
        name,
        type="Real",
        causality="parameter",
        start=float(value),
        unit=unit,
        minimum=minimum,
        description=f"{text} ({role})",
    )


def _theta_units(model: Arm) -> list[str]:
    return [_unit_text(p)[0] for p in model.unknown]


def _numbered(variables: list[Variable]) -> list[Variable]:
    """Value references: consecutive per fmi2Get/Set type, in declaration order."""
    counters: dict[str, int] = {}
    out = []
    for v in variables:
        vr = counters.get(v.api_type, 0)
        counters[v.api_type] = vr + 1
        out.append(Variable(**{**v.__dict__, "value_reference": vr}))
    return out


# -- the I/O layout: each FMU's inputs and outputs, one table per FMU ----------------------
@dataclass(frozen=True)
class Port:
    """One block of an FMU's inputs or outputs as its table declares it.

    ``size``: "n" (one element per joint), "l" (one per unknown parameter, described by its
    name as {p}) or "" (a scalar); ``unit``: an FMI unit, or :data:`THETA_UNITS` for the
    unknowns' own units. ``description`` is formatted with i (1-based) and p.
    """

    name: str
    causality: str  # input, output
    size: str
    unit: str | None
    description: str


#: The unit of a block whose elements have the units of the unknown parameters (theta_hat).
THETA_UNITS = "theta"
_UNUSED = " (used unless builtin_reference = true)"
#: The controller's inputs and outputs (11)-(12); their value references follow this order
#: (inputs first: :func:`io_variables`).
#: Everything that addresses them (the XML, config.h's VR_inputs/VR_outputs, the master's
#: columns) is made from this table, so a row may move or be added here alone.
CONTROLLER_IO: tuple[Port, ...] = (
    Port("q", "input", "n", "rad", "measured joint angle q{i}"),
    Port("dq", "input", "n", "rad/s", "measured joint speed dq{i}/dt"),
    Port("q_ref", "input", "n", "rad", "reference angle q_d{i}" + _UNUSED),
    Port("dq_ref", "input", "n", "rad/s", "reference speed dq_d{i}/dt" + _UNUSED),
    Port("ddq_ref", "input", "n", "rad/s2", "reference acceleration d2q_d{i}/dt2" + _UNUSED),
    Port("tau", "output", "n", "N.m", "joint torque tau{i} of the control law (11)"),
    Port(
        "theta_hat",
        "output",
        "l",
        THETA_UNITS,
        "estimate of the unknown parameter {p} (update law (12))",
    ),  # fmt: skip
    Port("e", "output", "n", "rad", "tracking error q{i} - q_d{i}"),
    Port("s", "output", "n", "rad/s", "filtered error s{i} = de{i}/dt + alpha e{i}"),
    Port("lambda", "output", "", "1/s", "lambda(t) of the update law"),
)
#: The plant's input and outputs (1): the outputs are its state (q, dq).
PLANT_IO: tuple[Port, ...] = (
    Port("tau", "input", "n", "N.m", "applied joint torque tau{i}"),
    Port("q", "output", "n", "rad", "joint angle q{i}"),
    Port("dq", "output", "n", "rad/s", "joint speed dq{i}/dt"),
)
#: The start value of every input (FMI 2.0 requires one).
INPUT_START = 0.0


class Columns:
    """Element names in order (``q[1] … q[n], dq[1], …``) and the columns of each block
    among them: the layout of one row of values as one fmi2Get/SetReal call passes it."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._slices: dict[str, slice] = {}
        for k, name in enumerate(self.names):
            block = name.split("[")[0]
            seen = self._slices.get(block)
            if seen is not None and seen.stop != k:
                raise ValueError(f"{name}: block {block} is not contiguous in {self.names}")
            self._slices[block] = slice(k if seen is None else seen.start, k + 1)

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"Columns({list(self.names)!r})"

    @property
    def blocks(self) -> list[str]:
        return list(self._slices)

    def slice(self, block: str) -> slice:
        """The columns of ``block`` (every element of an array, or the one of a scalar)."""
        return self._slices[block]

    def take(self, rows: Any, block: str) -> Any:
        """``rows[:, columns of block]``: (K, size) for an array, (K,) for a scalar."""
        cols = self._slices[block]
        return rows[:, cols.start] if self.names[cols.start] == block else rows[:, cols]


@dataclass(frozen=True)
class IoLayout:
    """The inputs and outputs of one FMU for one arm: the table (:data:`CONTROLLER_IO`,
    :data:`PLANT_IO`) with its sizes and units resolved."""

    role: str
    ports: tuple[Port, ...]
    #: block name -> element names (``q[1]`` …; a scalar's own name)
    elements: dict[str, tuple[str, ...]]
    #: block name -> the unit of each element
    units: dict[str, tuple[str | None, ...]]
    #: block name -> the unknown parameter of each element (blocks of size "l")
    of: dict[str, tuple[str, ...]]

    def columns(self, causality: str) -> Columns:
        """The element names of the ``causality`` ports, in the table's order (the order of
        their value references)."""
        return Columns([e for p in self.ports if p.causality == causality
                        for e in self.elements[p.name]])  # fmt: skip

    @property
    def inputs(self) -> Columns:
        return self.columns("input")

    @property
    def outputs(self) -> Columns:
        return self.columns("output")


def io_layout(role: str, arm: Arm) -> IoLayout:
    """The ``role`` FMU's layout for ``arm`` (the controller's model, the true plant)."""
    table = CONTROLLER_IO if role == "controller" else PLANT_IO
    sizes = {"n": arm.n, "l": arm.n_theta}
    theta_units = tuple(_theta_units(arm))
    elements, units, of = {}, {}, {}
    for p in table:
        if p.size:
            elements[p.name] = tuple(f"{p.name}[{i}]" for i in range(1, sizes[p.size] + 1))
        else:
            elements[p.name] = (p.name,)
        count = len(elements[p.name])
        units[p.name] = theta_units if p.unit == THETA_UNITS else (p.unit,) * count
        if p.size == "l":
            of[p.name] = tuple(arm.unknown)
    return IoLayout(role, table, elements, units, of)


def controller_layout(arm: Arm) -> IoLayout:
    """The controller's inputs and outputs for the model ``arm`` (:data:`CONTROLLER_IO`)."""
    return io_layout("controller", arm)


def plant_layout(arm: Arm) -> IoLayout:
    """The plant's inputs and outputs for the true arm ``arm`` (:data:`PLANT_IO`)."""
    return io_layout("plant", arm)


def io_variables(layout: IoLayout) -> list[Variable]:
    """The Real variables of ``layout``'s ports: the inputs, then the outputs, each in the
    table's order (so that each is one run of value references: :func:`io_groups`); the
    inputs start at 0."""
    out: list[Variable] = []
    for p in sorted(layout.ports, key=lambda p: p.causality != "input"):
        elements = layout.elements[p.name]
        kind: dict[str, Any] = {"type": "Real", "causality": p.causality}
        if p.causality == "input":
            kind["starts"] = [INPUT_START] * len(elements)
        if not p.size:
            start = kind.pop("starts", [None])[0]
            out.append(_scalar(p.name, start=start, unit=layout.units[p.name][0],
                               description=p.description, **kind))  # fmt: skip
            continue
        out += _array(p.name, len(elements), p.description, units=layout.units[p.name],
                      of=layout.of.get(p.name), **kind)  # fmt: skip
    return out


def io_groups(layout: IoLayout) -> dict[str, tuple[str, int]]:
    """The groups ``inputs`` and ``outputs`` of config.h (``VR_outputs``, ``N_outputs``):
    the C layer checks and copies them as whole vectors, never by arithmetic on the value
    references of neighbouring blocks."""
    return {
        name: (cols.names[0], len(cols))
        for name, cols in (("inputs", layout.inputs), ("outputs", layout.outputs))
        if len(cols)
    }


def controller_spec(
    scenario: Scenario, dependencies: dict[str, list[str]], model_identifier: str | None = None
) -> FmuSpec:
    """The controller FMU (11)–(12): inputs, outputs, parameters with the scenario's values.

    ``model_identifier``: the base of :func:`model_identifiers` (default from the scenario).
    """
    model = scenario.model
    n, l = model.n, model.n_theta
    traj = scenario.trajectory
    builtin = traj.kind == "sine_cosine"
    amplitude = traj.get("amplitude") if builtin else (0.0,) * n
    if not isinstance(amplitude, tuple):
        raise TypeError(f"trajectory amplitude: expected one value per joint, got {amplitude!r}")
    omega = traj.get("omega") if builtin else 0.0
    sched = scenario.lambda_schedule
    a, b, p = sched.coefficients()
    th_units = _theta_units(model)
    theta_names = ", ".join(model.unknown)
    layout = controller_layout(model)
    v = io_variables(layout)
    par: _Kind = {"type": "Real", "causality": "parameter"}
    v.append(_scalar("kp", start=scenario.kp, unit="N.m/rad", minimum=0.0,
                     description="Kp = kp I (13)", **par))  # fmt: skip
    v.append(_scalar("kv", start=scenario.kv, unit="N.m.s/rad", minimum=0.0,
                     description="Kv = kv I (13)",
                     **par))  # fmt: skip
    v.append(_scalar("alpha", start=scenario.alpha, unit="1/s", minimum=0.0,
                     description="alpha of s = de/dt + alpha e", **par))  # fmt: skip
    v += _array("gamma", l, starts=list(scenario.gamma), minimum=0.0,
                description="diagonal entry {i} of the adaptation gain Gamma", **par)  # fmt: skip
    v += _array("theta_hat0", l, starts=scenario.theta_hat0, units=th_units, of=model.unknown,
                description="initial estimate of {p}", **par)  # fmt: skip
    v.append(
        _scalar(
            "lambda_kind",
            type="Enumeration",
            causality="parameter",
            start=LAMBDA_KIND_CODES[sched.kind],
            minimum=min(LAMBDA_KIND_CODES.values()),
            maximum=max(LAMBDA_KIND_CODES.values()),
            description="lambda schedule: none (lambda = 0), exponential (a exp(-b t)), "
            "power (a (t+1)^-p), sigma (constant a, leak to 0)",
        )  # fmt: skip
    )
    for name, value, unit in (("lambda_a", a, "1/s"), ("lambda_b", b, "1/s"),
                              ("lambda_p", p, None)):  # fmt: skip
        v.append(_scalar(name, start=value, unit=unit, minimum=0.0,
                         description=f"{name[-1]} of lambda(t)", **par))  # fmt: skip
    v.append(
        _switch(
            "lambda_anchor_initial",
            sched.anchor_initial,
            "true: theta_hat leaks towards theta_hat0 (variant law); false: to 0",
        )
    )
    for name, value in zip(model.known_names(), model.theta0(), strict=True):
        v.append(_parameter(name, value, f"known, theta0; {theta_names} unknown"))
    v.append(
        _switch(
            "builtin_reference",
            False,
            "false (default): the reference is the q_ref, dq_ref, ddq_ref inputs; true: the "
            "built-in sine-cosine reference (reference_amplitude, reference_omega) and the "
            "reference inputs are ignored",
        )
    )
    v += _array("reference_amplitude", n, starts=list(amplitude), unit="rad",
                description="amplitude A{i} of the built-in reference", **par)  # fmt: skip
    v.append(_scalar("reference_omega", start=omega, unit="rad/s",
                     description="omega of the built-in reference", **par))  # fmt: skip
    v.append(
        _switch(
            "extrapolate_inputs",
            True,
            "true: inside a step, q and the reference inputs follow their "
            "first-order Taylor extrapolation; false: they are held",
        )
    )
    v += _integration(1, scenario.step, "the update law")
    return FmuSpec(
        model_identifier=model_identifiers(scenario, model_identifier)["controller"],
        model_name=xml_text(f"vatc controller ({scenario.name})"),
        description=xml_text(
            f"Variant adaptive tracking controller (11)-(12): {model.name}, theta = [{theta_names}]"
        ),
        built_from=built_from(scenario, "controller"),
        variables=_numbered(v),
        dependencies=dependencies,
        groups={
            "theta0": (model.known_names()[0], len(model.known_names())),
            **io_groups(layout),
        },
        default_experiment=(0.0, scenario.horizon, scenario.step),
    )


def plant_spec(
    scenario: Scenario, n_substeps: int = 1, model_identifier: str | None = None
) -> FmuSpec:
    """The manipulator FMU: the true plant (``scenario.plant_model()``) with RK4 sub-steps.

    The RK4 step is at most ``max_step`` (default a quarter of the scenario's step), whatever
    the master's communication step.
    """
    truth = scenario.plant_model()
    n = truth.n
    dist = scenario.plant
    amp = list(dist.disturbance_amplitude) or [0.0] * n
    layout = plant_layout(truth)
    v = io_variables(layout)
    for name, value in truth.parameter_values().items():
        role = "unknown to the controller" if name in truth.unknown else "known"
        v.append(_parameter(name, value, f"true value, {role}"))
    par: _Kind = {"type": "Real", "causality": "parameter"}
    v += _array("q0", n, starts=list(scenario.q0), unit="rad",
                description="initial joint angle q{i}(0)", **par)  # fmt: skip
    v += _array("dq0", n, starts=list(scenario.dq0), unit="rad/s",
                description="initial joint speed dq{i}(0)", **par)  # fmt: skip
    v += _array("disturbance_amplitude", n, starts=amp, unit="N.m",
                description="amplitude of the torque disturbance d{i}(t) = a{i} sin(omega t)",
                **par)  # fmt: skip
    v.append(_scalar("disturbance_omega", start=dist.disturbance_omega, unit="rad/s",
                     description="omega of the torque disturbance", **par))  # fmt: skip
    v += _integration(n_substeps, scenario.step / PLANT_STEPS_PER_STEP, "the dynamics")
    return FmuSpec(
        model_identifier=model_identifiers(scenario, model_identifier)["plant"],
        model_name=xml_text(f"vatc plant ({scenario.name})"),
        description=xml_text(
            f"Spatial {n}-joint manipulator {truth.name} from URDF {Path(truth.urdf).name} "
            f"({truth.base_link} to {truth.tip_link}): Lagrangian dynamics, gravity "
            f"{truth.gravity} m/s2 along -z of the URDF root"
            if isinstance(truth, SpatialArmDescription)
            else f"Planar {n}-link manipulator {truth.name}: Lagrangian dynamics, "
            f"gravity {truth.gravity} m/s2 at {math.degrees(truth.gravity_angle):g} deg, "
            f"{truth.angles} angles"
        ),
        built_from=built_from(scenario, "plant"),
        variables=_numbered(v),
        dependencies={name: [] for name in layout.outputs.names},  # states: no feedthrough
        groups={
            "params": (truth.parameter_names()[0], len(truth.parameter_names())),
            **io_groups(layout),
        },
        default_experiment=(0.0, scenario.horizon, scenario.step),
    )


# -- identity: the model identifiers and what the FMU was built from ------------------------
ROLES = ("controller", "plant")


def model_identifiers(scenario: Scenario, base: str | None = None) -> dict[str, str]:
    """{"controller": ..., "plant": ...}: ``<base>_controller`` and ``<base>_plant``.

    ``base`` (``--model-identifier``) must be a C identifier; by default it is made from the
    scenario's name (``vatc_paper_literal``), so that two scenarios' FMUs do not clash in one
    importing tool.
    """
    longest = MAX_IDENTIFIER - len("_controller")
    if base is None:
        base = c_identifier(f"vatc_{scenario.name}", longest)
    elif c_identifier(base, longest) != base:
        raise VatcInputError(
            "--model-identifier",
            f"a C identifier (letter first, then letters, digits, _; at most {longest} characters)",
            base,
        )
    return {role: f"{base}_{role}" for role in ROLES}


def arm_structure(arm: Arm) -> dict[str, Any]:
    """What of ``arm`` is compiled into an FMU's equations (not settable as a parameter)."""
    return {
        "n": arm.n,
        "angles": arm.angles,
        "gravity": float(arm.gravity),
        "gravity_angle": float(arm.gravity_angle),
        "unknown": list(arm.unknown),
        "parameters": list(arm.parameter_names()),
        # a URDF arm: its chain (the kinematics are compiled in)
        **(
            {"urdf": Path(arm.urdf).name, "chain": [arm.base_link, arm.tip_link]}
            if isinstance(arm, SpatialArmDescription)
            else {}
        ),
    }


def built_from(scenario: Scenario, role: str) -> dict[str, Any]:
    """What the ``role`` FMU of ``scenario`` is built from: the vatc version, the scenario's
    name, the arm's structure (:func:`arm_structure`) and its parameter values.

    The controller holds the scenario's model (known parameters, the unknowns' nominal
    values), the plant the true arm (``scenario.plant_model()``).
    """
    arm = scenario.model if role == "controller" else scenario.plant_model()
    return {
        "generator": f"vatc {__version__}",
        "fmu": role,
        "scenario": scenario.name,
        "arm": arm.name,
        "structure": arm_structure(arm),
        "parameter_values": {k: float(v) for k, v in arm.parameter_values().items()},
    }


# -- FMI 3.0: blocks of equal elements become arrays --------------------------------------
#: The FMI 3.0 type of each FMI 2.0 type.
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration",
              "Boolean": "Boolean"}  # fmt: skip


@dataclass(frozen=True)
class Fmi3Variable:
    """One FMI 3.0 variable: a block of ``elements`` (an array if ``shape``), vr from 1 (0 is
    the independent variable time)."""

    name: str
    value_reference: int
    elements: tuple[Variable, ...]
    shape: tuple[int, ...] = ()

    @property
    def first(self) -> Variable:
        return self.elements[0]

    @property
    def type(self) -> str:
        return FMI3_TYPES[self.first.type]

    @property
    def description(self) -> str:
        return self.first.block_description if self.shape else self.first.description


def _fits_array(elements: list[Variable]) -> bool:
    """A block (even of one element) is one FMI 3.0 array when its elements differ only in
    name and start, so that its name does not depend on the arm."""
    keys = {(v.type, v.causality, v.unit, v.minimum, v.maximum) for v in elements}
    return len(keys) == 1 and all(v.name.endswith("]") for v in elements)


def fmi3_variables(spec: FmuSpec) -> list[Fmi3Variable]:
    """The FMI 3.0 variables of ``spec``: each block an array where it fits (same type,
    causality, unit and bounds: q, tau, gamma, ...), else its elements as scalars (e.g. the
    θ̂ of unknowns with different units)."""
    blocks: dict[str, list[Variable]] = {}
    for v in spec.variables:
        blocks.setdefault(v.block or v.name, []).append(v)
    out: list[Fmi3Variable] = []
    for name, elements in blocks.items():
        if _fits_array(elements):
            out.append(Fmi3Variable(name, len(out) + 1, tuple(elements), (len(elements),)))
        else:
            out += [Fmi3Variable(v.name, len(out) + 1 + k, (v,)) for k, v in enumerate(elements)]
    return out
