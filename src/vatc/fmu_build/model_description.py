"""``modelDescription.xml`` (FMI 2.0 or FMI 3.0 co-simulation) of one
:class:`~.variables.FmuSpec`, written with ``xml.etree.ElementTree`` (every attribute and
text escaped by the library; free text passed through :func:`vatc.fmu_build.names.xml_text`
first).

What the FMU was built from (:func:`vatc.fmu_build.variables.built_from`) is stored as JSON
in ``<VendorAnnotations><Tool name="vatc"><BuiltFrom>`` (FMI 2.0),
``<Annotations><Annotation type="vatc"><BuiltFrom>`` (FMI 3.0), and in ``resources/``.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

from vatc import __version__
from vatc.control.schedules import KIND_CODES as LAMBDA_KIND_CODES
from vatc.fmu_build.variables import (
    LAMBDA_KIND_TYPE,
    UNITS,
    Fmi3Variable,
    FmuSpec,
    Variable,
    controller_spec,
    fmi3_variables,
    plant_spec,
)

# controller_spec and plant_spec are imported from here by vatc.cosim.master
__all__ = ["controller_spec", "model_description_xml", "number", "plant_spec"]

#: FMI 3.0 value reference of the independent variable (time).
FMI3_TIME_VR = 0

#: The vendor annotation tool name under which vatc stores what the FMU was built from.
TOOL = "vatc"

LOG_CATEGORIES = (
    ("logStatusError", "calls that return fmi2Error"),
    ("logStatusDiscard", "steps that return fmi2Discard"),
    ("logAll", "every call (with fmi2SetDebugLogging)"),
)


def number(value: float | int | bool) -> str:
    """An attribute value: ``true``/``false``, integers as such, floats by ``repr``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _sub(parent: ET.Element, tag: str, **attrs: str | None) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v for k, v in attrs.items() if v is not None})


def _co_simulation(root: ET.Element, spec: FmuSpec, source_files: list[str]) -> None:
    cs = _sub(
        root,
        "CoSimulation",
        modelIdentifier=spec.model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
        canNotUseMemoryManagementFunctions="false",
        canInterpolateInputs="false",
        maxOutputDerivativeOrder="0",
        providesDirectionalDerivative="false",
    )
    files = _sub(cs, "SourceFiles")
    for name in source_files:
        _sub(files, "File", name=name)


def _identity(name: str, vr: int, description: str, v: Variable) -> dict[str, str | None]:
    """The attributes that name a variable and its causality (both FMI versions)."""
    return {
        "name": name,
        "valueReference": str(vr),
        "description": description,
        "causality": v.causality,
        "variability": v.variability,
        "initial": v.initial,
    }


def _value_attributes(v: Variable, start: str | None) -> dict[str, str | None]:
    """The attributes of a variable's type: declared type, unit, bounds, start."""
    return {
        "declaredType": LAMBDA_KIND_TYPE if v.type == "Enumeration" else None,
        "unit": v.unit,
        "min": None if v.minimum is None else number(v.minimum),
        "max": None if v.maximum is None else number(v.maximum),
        "start": start,
    }


def _scalar_variable(parent: ET.Element, v: Variable) -> None:
    sv = _sub(parent, "ScalarVariable", **_identity(v.name, v.value_reference, v.description, v))
    _sub(sv, v.type, **_value_attributes(v, None if v.start is None else number(v.start)))


def _root(spec: FmuSpec, version: str, token: tuple[str, str]) -> ET.Element:
    attrs = {
        "fmiVersion": version,
        "modelName": spec.model_name,
        token[0]: token[1],
        "description": spec.description,
        "generationTool": f"vatc {__version__} (CasADi code generation)",
        "variableNamingConvention": "structured",
    }
    return ET.Element("fmiModelDescription", attrs)


def _units_types_categories(root: ET.Element, spec: FmuSpec, enumeration: tuple) -> None:
    """UnitDefinitions, TypeDefinitions, LogCategories, DefaultExperiment (both versions).
    ``enumeration``: the (type element, item parent) tags of the λ kind enumeration."""
    units = _sub(root, "UnitDefinitions")
    for u in sorted({v.unit for v in spec.variables if v.unit}):
        _sub(_sub(units, "Unit", name=u), "BaseUnit", **{k: str(e) for k, e in UNITS[u].items()})
    if any(v.type == "Enumeration" for v in spec.variables):
        enum = _sub(_sub(root, "TypeDefinitions"), enumeration[0], name=LAMBDA_KIND_TYPE)
        if enumeration[1]:
            enum = _sub(enum, enumeration[1])
        for kind, code in LAMBDA_KIND_CODES.items():
            _sub(enum, "Item", name=kind, value=str(code))
    categories = _sub(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        _sub(categories, "Category", name=name, description=text)
    start, stop, step = map(number, spec.default_experiment)
    _sub(root, "DefaultExperiment", startTime=start, stopTime=stop, stepSize=step)


def _built_from(parent: ET.Element, spec: FmuSpec) -> None:
    node = _sub(parent, "BuiltFrom", format="json")
    node.text = json.dumps(spec.built_from, sort_keys=True)


def _initial_dependencies(spec: FmuSpec, output: str) -> list[str]:
    """What ``output`` depends on in Initialization Mode: the inputs of its Outputs entry and
    the parameters (the knowns there are the inputs and the variables with initial = exact).
    Every parameter is listed (a superset is allowed: an unlisted known is one it does not
    depend on); what matters is that no other input is, so that an importer sees no
    algebraic loop through the plant's τ at t = 0. Without the attribute FMI means "depends
    on every known", τ included."""
    return spec.dependencies.get(output, []) + [
        v.name for v in spec.variables if v.causality == "parameter"
    ]


def _text(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def model_description_xml(spec: FmuSpec, guid: str, source_files: list[str]) -> str:
    """modelDescription.xml (FMI 2.0 co-simulation) for ``spec``."""
    root = _root(spec, "2.0", ("guid", guid))
    root.set("numberOfEventIndicators", "0")
    _co_simulation(root, spec, source_files)
    _units_types_categories(root, spec, ("SimpleType", "Enumeration"))
    if spec.built_from:
        _built_from(_sub(_sub(root, "VendorAnnotations"), "Tool", name=TOOL), spec)
    variables = _sub(root, "ModelVariables")
    index = {}
    for k, v in enumerate(spec.variables, start=1):
        index[v.name] = k
        variables.append(ET.Comment(f" {k} "))
        _scalar_variable(variables, v)
    structure = _sub(root, "ModelStructure")
    outputs = [v for v in spec.variables if v.causality == "output"]
    block = _sub(structure, "Outputs")
    for v in outputs:
        deps = " ".join(str(index[d]) for d in spec.dependencies.get(v.name, []))
        _sub(block, "Unknown", index=str(index[v.name]), dependencies=deps)
    block = _sub(structure, "InitialUnknowns")
    for v in outputs:
        known = sorted(index[d] for d in _initial_dependencies(spec, v.name))
        deps = " ".join(map(str, known))
        _sub(block, "Unknown", index=str(index[v.name]), dependencies=deps)
    return _text(root)


def _fmi3_variable(parent: ET.Element, f: Fmi3Variable) -> None:
    v = f.first
    starts = [e.start for e in f.elements if e.start is not None]
    if starts and len(starts) != len(f.elements):
        raise ValueError(f"{f.name}: a start value for some elements of the array only")
    start = " ".join(number(x) for x in starts) if starts else None
    attrs = _identity(f.name, f.value_reference, f.description, v)
    node = _sub(parent, f.type, **attrs, **_value_attributes(v, start))
    for size in f.shape:
        _sub(node, "Dimension", start=str(size))


def model_description_xml3(spec: FmuSpec, token: str) -> str:
    """modelDescription.xml (FMI 3.0 co-simulation) for ``spec``: Float64, Int32, Boolean and
    Enumeration variables, blocks as arrays where they fit (:func:`fmi3_variables`)."""
    root = _root(spec, "3.0", ("instantiationToken", token))
    _sub(
        root,
        "CoSimulation",
        modelIdentifier=spec.model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
    )
    _units_types_categories(root, spec, ("EnumerationType", None))
    variables = _sub(root, "ModelVariables")
    _sub(variables, "Float64", name="time", valueReference=str(FMI3_TIME_VR),
         causality="independent", variability="continuous",
         description="simulation time")  # fmt: skip
    fmi3 = fmi3_variables(spec)
    vr_of = {e.name: f.value_reference for f in fmi3 for e in f.elements}
    for f in fmi3:
        _fmi3_variable(variables, f)
    structure = _sub(root, "ModelStructure")
    outputs = [f for f in fmi3 if f.first.causality == "output"]
    for f in outputs:
        deps = sorted({vr_of[d] for e in f.elements for d in spec.dependencies.get(e.name, [])})
        _sub(structure, "Output", valueReference=str(f.value_reference),
             dependencies=" ".join(map(str, deps)))  # fmt: skip
    for f in outputs:
        deps = sorted({vr_of[d] for e in f.elements for d in _initial_dependencies(spec, e.name)})
        _sub(structure, "InitialUnknown", valueReference=str(f.value_reference),
             dependencies=" ".join(map(str, deps)))  # fmt: skip
    if spec.built_from:
        _built_from(_sub(_sub(root, "Annotations"), "Annotation", type=TOOL), spec)
    return _text(root)


def read_built_from(xml_text: str) -> dict | None:
    """The ``BuiltFrom`` annotation of a modelDescription.xml, or None if it has none."""
    root = ET.fromstring(xml_text)
    tools = [(t.get("name"), t) for t in root.iterfind("VendorAnnotations/Tool")]
    tools += [(a.get("type"), a) for a in root.iterfind("Annotations/Annotation")]
    for name, tool in tools:
        node = tool.find("BuiltFrom")
        if name == TOOL and node is not None and node.text:
            return json.loads(node.text)
    return None
