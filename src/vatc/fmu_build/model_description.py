"""The variables of the two FMUs, and everything written from them.

One list of :class:`Variable` per FMU is the single source for ``modelDescription.xml``, the
generated ``config.h`` (value references, causality, start values, ranges) the C layer checks
every call against, and the variable tables of ``docs/fmu.md`` (``vatc fmu variables``).
Scenario values become the start values of the parameters.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from vatc import __version__
from vatc.control.schedules import KINDS as LAMBDA_KINDS
from vatc.model.description import ArmDescription
from vatc.model.spatial import spatial_parameter_info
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
PARAMETER_TEXT = {
    "m": "mass of link {i}",
    "l": "length of link {i}",
    "lc": "distance from joint {i} to the centre of mass of link {i}",
    "I": "inertia of link {i} about its centre of mass",
    "mlc": "first moment m{i}·lc{i} of link {i} about joint {i}",
    "J": "inertia of link {i} about joint {i}",
}
LAMBDA_KIND_TYPE = "LambdaKind"
#: Causality codes shared with templates/model.h.
CAUSALITY_CODE = {"parameter": "CAUS_PARAMETER", "input": "CAUS_INPUT", "output": "CAUS_OUTPUT"}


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
    minimum: int | None = None
    maximum: int | None = None
    value_reference: int = -1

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
    #: C name -> (first variable, count): runs of consecutive Reals the model file passes to
    #: CasADi as one vector (e.g. theta0 = the known parameters in ``known_names`` order)
    groups: dict[str, tuple[str, int]] = field(default_factory=dict)

    def by_name(self) -> dict[str, Variable]:
        return {v.name: v for v in self.variables}

    def of_type(self, api_type: str) -> list[Variable]:
        return [v for v in self.variables if v.api_type == api_type]


def _array(
    block: str,
    size: int,
    description: str,
    starts: Sequence[float | int | bool] | None = None,
    units: Sequence[str] | None = None,
    of: Sequence[str] | None = None,
    **kw: Any,
) -> list[Variable]:
    """block[1] … block[size]. ``description`` is formatted with i (1-based) and p = of[i - 1]
    (e.g. the unknown parameter of theta_hat[i]); ``starts`` and ``units`` are per element."""
    return [
        Variable(
            name=f"{block}[{i}]",
            block=block,
            description=description.format(i=i, p=None if of is None else of[i - 1]),
            start=None if starts is None else starts[i - 1],
            **({} if units is None else {"unit": units[i - 1]}),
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


def _n_substeps(start: int, of_what: str) -> Variable:
    """The RK4 sub-steps per communication step (an Integer parameter, 1 … 100000)."""
    return _scalar(
        "n_substeps",
        type="Integer",
        causality="parameter",
        start=start,
        minimum=1,
        maximum=100000,
        description=f"RK4 steps of {of_what} per communication step",
    )


def _unit_text(name: str) -> tuple[str, str]:
    """(unit, text) of a parameter: planar names, or a URDF body's mc{k}_x, I{k}_zz, ..."""
    spatial = spatial_parameter_info(name)
    if spatial is not None:
        return spatial
    field_name = name.rstrip("0123456789")
    i = name[len(field_name) :]
    return PARAMETER_UNITS[field_name], PARAMETER_TEXT[field_name].format(i=i)


def _parameter(name: str, value: float, role: str) -> Variable:
    unit, text = _unit_text(name)
    return _scalar(
        name,
        type="Real",
        causality="parameter",
        start=float(value),
        unit=unit,
        description=f"{text} ({role})",
    )


def _theta_units(model: ArmDescription) -> list[str]:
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


def controller_spec(scenario: Scenario, dependencies: dict[str, list[str]]) -> FmuSpec:
    """The controller FMU (11)–(12): inputs, outputs, parameters with the scenario's values."""
    model = scenario.model
    n, l = model.n, model.n_theta
    traj = scenario.trajectory
    builtin = traj.kind == "sine_cosine"
    amplitude = traj.get("amplitude") if builtin else (0.0,) * n
    omega = traj.get("omega") if builtin else 0.0
    sched = scenario.lambda_schedule
    a, b, p = sched.coefficients()
    th_units = _theta_units(model)
    theta_names = ", ".join(model.unknown)
    v: list[Variable] = []
    real_in = {"type": "Real", "causality": "input", "starts": [0.0] * n}
    v += _array("q", n, unit="rad", description="measured joint angle q{i}", **real_in)
    v += _array("dq", n, unit="rad/s", description="measured joint speed dq{i}/dt", **real_in)
    v += _array("q_ref", n, unit="rad", description="reference angle q_d{i}", **real_in)
    v += _array("dq_ref", n, unit="rad/s", description="reference speed dq_d{i}/dt", **real_in)
    v += _array(
        "ddq_ref", n, unit="rad/s2", description="reference acceleration d2q_d{i}/dt2", **real_in
    )
    out = {"type": "Real", "causality": "output"}
    v += _array("tau", n, unit="N.m", description="joint torque tau{i} of the control law (11)",
                **out)  # fmt: skip
    v += _array("theta_hat", l, units=th_units, of=model.unknown,
                description="estimate of the unknown parameter {p} (update law (12))",
                **out)  # fmt: skip
    v += _array("e", n, unit="rad", description="tracking error q{i} - q_d{i}", **out)
    v += _array("s", n, unit="rad/s", description="filtered error s{i} = de{i}/dt + alpha e{i}",
                **out)  # fmt: skip
    v.append(_scalar("lambda", unit="1/s", description="lambda(t) of the update law", **out))
    par = {"type": "Real", "causality": "parameter"}
    v.append(_scalar("kp", start=scenario.kp, unit="N.m/rad", description="Kp = kp I (13)", **par))
    v.append(_scalar("kv", start=scenario.kv, unit="N.m.s/rad", description="Kv = kv I (13)",
                     **par))  # fmt: skip
    v.append(_scalar("alpha", start=scenario.alpha, unit="1/s",
                     description="alpha of s = de/dt + alpha e", **par))  # fmt: skip
    v += _array("gamma", l, starts=list(scenario.gamma),
                description="diagonal entry {i} of the adaptation gain Gamma", **par)  # fmt: skip
    v += _array("theta_hat0", l, starts=scenario.theta_hat0, units=th_units, of=model.unknown,
                description="initial estimate of {p}", **par)  # fmt: skip
    v.append(
        _scalar(
            "lambda_kind",
            type="Enumeration",
            causality="parameter",
            start=LAMBDA_KINDS.index(sched.kind) + 1,
            minimum=1,
            maximum=len(LAMBDA_KINDS),
            description="lambda schedule: none (lambda = 0), exponential (a exp(-b t)), "
            "power (a (t+1)^-p), sigma (constant a, leak to 0)",
        )  # fmt: skip
    )
    v.append(_scalar("lambda_a", start=a, unit="1/s", description="a of lambda(t)", **par))
    v.append(_scalar("lambda_b", start=b, unit="1/s", description="b of lambda(t)", **par))
    v.append(_scalar("lambda_p", start=p, description="p of lambda(t)", **par))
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
            builtin,
            "true: use the built-in sine-cosine reference instead of the "
            "q_ref, dq_ref, ddq_ref inputs",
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
    v.append(_n_substeps(1, "the update law"))
    return FmuSpec(
        model_identifier="vatc_controller",
        model_name=f"vatc controller ({scenario.name})",
        description="Variant adaptive tracking controller (11)-(12): "
        f"{model.name}, theta = [{theta_names}]",
        variables=_numbered(v),
        dependencies=dependencies,
        groups={"theta0": (model.known_names()[0], len(model.known_names()))},
        default_experiment=(0.0, scenario.horizon, scenario.step),
    )


def plant_spec(scenario: Scenario, n_substeps: int = 4) -> FmuSpec:
    """The manipulator FMU: the true plant (``scenario.plant_model()``) with RK4 sub-steps."""
    truth = scenario.plant_model()
    n = truth.n
    dist = scenario.plant
    amp = list(dist.disturbance_amplitude) or [0.0] * n
    v: list[Variable] = []
    v += _array("tau", n, type="Real", causality="input", starts=[0.0] * n, unit="N.m",
                description="applied joint torque tau{i}")  # fmt: skip
    out = {"type": "Real", "causality": "output"}
    v += _array("q", n, unit="rad", description="joint angle q{i}", **out)
    v += _array("dq", n, unit="rad/s", description="joint speed dq{i}/dt", **out)
    for name, value in truth.parameter_values().items():
        role = "unknown to the controller" if name in truth.unknown else "known"
        v.append(_parameter(name, value, f"true value, {role}"))
    par = {"type": "Real", "causality": "parameter"}
    v += _array("q0", n, starts=list(scenario.q0), unit="rad",
                description="initial joint angle q{i}(0)", **par)  # fmt: skip
    v += _array("dq0", n, starts=list(scenario.dq0), unit="rad/s",
                description="initial joint speed dq{i}(0)", **par)  # fmt: skip
    v += _array("disturbance_amplitude", n, starts=amp, unit="N.m",
                description="amplitude of the torque disturbance d{i}(t) = a{i} sin(omega t)",
                **par)  # fmt: skip
    v.append(_scalar("disturbance_omega", start=dist.disturbance_omega, unit="rad/s",
                     description="omega of the torque disturbance", **par))  # fmt: skip
    v.append(_n_substeps(n_substeps, "the dynamics"))
    return FmuSpec(
        model_identifier="vatc_plant",
        model_name=f"vatc plant ({scenario.name})",
        description=(
            f"Spatial {n}-joint manipulator {truth.name} from URDF {Path(truth.urdf).name} "
            f"({truth.base_link} to {truth.tip_link}): Lagrangian dynamics, gravity "
            f"{truth.gravity} m/s2 along -z of the URDF root"
            if getattr(truth, "spatial", False)
            else f"Planar {n}-link manipulator {truth.name}: Lagrangian dynamics, "
            f"gravity {truth.gravity} m/s2 at {math.degrees(truth.gravity_angle):g} deg, "
            f"{truth.angles} angles"
        ),
        variables=_numbered(v),
        dependencies={f"{b}[{i}]": [] for b in ("q", "dq") for i in range(1, n + 1)},
        groups={
            "x": ("q[1]", 2 * n),
            "params": (truth.parameter_names()[0], len(truth.parameter_names())),
        },
        default_experiment=(0.0, scenario.horizon, scenario.step),
    )


# -- modelDescription.xml ------------------------------------------------------------------
def _fmt(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def model_description_xml(spec: FmuSpec, guid: str, source_files: list[str]) -> str:
    """modelDescription.xml (FMI 2.0 co-simulation) for ``spec``."""
    units = sorted({v.unit for v in spec.variables if v.unit})
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(spec.model_name)}",
        f'  guid="{guid}"',
        f"  description={quoteattr(spec.description)}",
        f'  generationTool="vatc {__version__} (CasADi code generation)"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        "  <CoSimulation",
        f'    modelIdentifier="{spec.model_identifier}"',
        '    canHandleVariableCommunicationStepSize="true"',
        '    canGetAndSetFMUstate="true"',
        '    canSerializeFMUstate="true"',
        '    canNotUseMemoryManagementFunctions="false"',
        '    canInterpolateInputs="false"',
        '    maxOutputDerivativeOrder="0"',
        '    providesDirectionalDerivative="false">',
        "    <SourceFiles>",
        *[f'      <File name="{f}"/>' for f in source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        "  <UnitDefinitions>",
    ]
    for u in units:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        lines.append(f'    <Unit name="{u}"><BaseUnit {exps}/></Unit>')
    lines.append("  </UnitDefinitions>")
    if any(v.type == "Enumeration" for v in spec.variables):
        lines += [
            "  <TypeDefinitions>",
            f'    <SimpleType name="{LAMBDA_KIND_TYPE}">',
            "      <Enumeration>",
            *[
                f'        <Item name="{k}" value="{i}"/>'
                for i, k in enumerate(LAMBDA_KINDS, start=1)
            ],
            "      </Enumeration>",
            "    </SimpleType>",
            "  </TypeDefinitions>",
        ]
    lines += [
        "  <LogCategories>",
        '    <Category name="logStatusError" description="calls that return fmi2Error"/>',
        '    <Category name="logStatusDiscard" description="steps that return fmi2Discard"/>',
        '    <Category name="logAll" description="every call (with fmi2SetDebugLogging)"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>'.format(
            *map(_fmt, spec.default_experiment)
        ),
        "  <ModelVariables>",
    ]
    index = {}
    for k, v in enumerate(spec.variables, start=1):
        index[v.name] = k
        attrs = [
            f"name={quoteattr(v.name)}",
            f'valueReference="{v.value_reference}"',
            f"description={quoteattr(v.description)}",
            f'causality="{v.causality}"',
            f'variability="{v.variability}"',
        ]
        if v.initial:
            attrs.append(f'initial="{v.initial}"')
        inner = []
        if v.type == "Enumeration":
            inner.append(f'declaredType="{LAMBDA_KIND_TYPE}"')
        if v.unit:
            inner.append(f'unit="{v.unit}"')
        if v.minimum is not None:
            inner.append(f'min="{v.minimum}"')
        if v.maximum is not None:
            inner.append(f'max="{v.maximum}"')
        if v.start is not None:
            inner.append(f'start="{_fmt(v.start)}"')
        lines.append(f"    <!-- {k} --><ScalarVariable {' '.join(attrs)}>")
        lines.append(f"      <{v.type} {' '.join(inner)}/>".replace(" />", "/>"))
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    outputs = [v for v in spec.variables if v.causality == "output"]
    for v in outputs:
        deps = " ".join(str(index[d]) for d in spec.dependencies.get(v.name, []))
        lines.append(f'      <Unknown index="{index[v.name]}" dependencies="{deps}"/>')
    lines += ["    </Outputs>", "    <InitialUnknowns>"]
    for v in outputs:
        lines.append(f'      <Unknown index="{index[v.name]}"/>')
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


# -- config.h (the C layer's view of the same variables) -----------------------------------
def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_number(value: float | int | bool) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    return _fmt(value)


def config_header(spec: FmuSpec, guid: str, sizes: dict[str, int]) -> str:
    """``config.h``: identifiers, value references of each block, per-type variable tables."""
    out = [
        f"/* Generated by vatc {__version__} from the same variable list as",
        "   modelDescription.xml. Do not edit: run `vatc fmu build` again. */",
        "#ifndef VATC_CONFIG_H",
        "#define VATC_CONFIG_H",
        "",
        f"#define MODEL_IDENTIFIER {spec.model_identifier}",
        f"#define MODEL_GUID {_c_str(guid)}",
        "",
    ]
    for key, value in sizes.items():
        out.append(f"#define {key} {max(int(value), 1)}")
    out.append("")
    for api in ("Real", "Integer", "Boolean"):
        vs = spec.of_type(api)
        out.append(f"#define N_{api.upper()} {len(vs)}")
    out.append("")
    sizes_of = Counter(v.block for v in spec.variables)
    for v in spec.variables:
        if v.block in sizes_of:  # the first element of each block
            out.append(f"#define VR_{v.block} {v.value_reference}")
            out.append(f"#define N_{v.block} {sizes_of.pop(v.block)}")
    names = [v.name for v in spec.variables]
    for group, (first, count) in spec.groups.items():
        k = names.index(first)
        run = spec.variables[k : k + count]
        vrs = [w.value_reference for w in run]
        # the C side reads the group as one array: it must be consecutive Reals
        assert len(run) == count and all(w.api_type == "Real" for w in run), group
        assert vrs == list(range(vrs[0], vrs[0] + count)), group
        out.append(f"#define VR_{group} {vrs[0]}")
        out.append(f"#define N_{group} {count}")
    out.append("")
    for api in ("Real", "Integer", "Boolean"):
        vs = spec.of_type(api)
        tag = api.upper()
        n = max(len(vs), 1)
        names = ", ".join(_c_str(v.name) for v in vs) or "0"
        caus = ", ".join(CAUSALITY_CODE[v.causality] for v in vs) or "0"
        starts = ", ".join(_c_number(v.start if v.start is not None else 0) for v in vs) or "0"
        ctype = {"Real": "double", "Integer": "int", "Boolean": "int"}[api]
        out += [
            f"static const char *const {tag}_NAMES[{n}] = {{{names}}};",
            f"static const unsigned char {tag}_CAUSALITY[{n}] = {{{caus}}};",
            f"static const {ctype} {tag}_START[{n}] = {{{starts}}};",
        ]
        if api == "Integer":
            lo = ", ".join(str(v.minimum if v.minimum is not None else 1) for v in vs) or "0"
            hi = ", ".join(str(v.maximum if v.maximum is not None else 1) for v in vs) or "0"
            out += [
                f"static const int INTEGER_MIN[{n}] = {{{lo}}};",
                f"static const int INTEGER_MAX[{n}] = {{{hi}}};",
            ]
        out.append("")
    out += ["#endif", ""]
    return "\n".join(out)


# -- docs ----------------------------------------------------------------------------------
def variables_markdown(spec: FmuSpec) -> str:
    """The variable table of ``spec`` as Markdown (docs/fmu.md)."""
    rows = [
        "| name | vr | type | causality | variability | start | unit | description |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in spec.variables:
        start = "" if v.start is None else _fmt(v.start)
        rows.append(
            f"| `{v.name}` | {v.value_reference} | {v.type} | {v.causality} | {v.variability} "
            f"| {start} | {v.unit or ''} | {v.description} |"
        )
    return "\n".join(rows)
